"""The benchmark: episodes, the closed loop around a policy, and what is made of its results.

Where a thing lives:

* episodes: :mod:`.protocol` (the paper's constants and readings), :mod:`.specs` (one
  episode), :mod:`.prompts`, :mod:`.suites` (the seen / unseen / zero-shot suites);
* the closed loop: :mod:`.env` (Gymnasium), :mod:`.policy` (the Policy protocol and the
  built-in policies), :mod:`.contract` and :mod:`.onnx_policy` (ONNX policies),
  :mod:`.harness` (``uavtrack evaluate``), :mod:`.scoring` (the built-in policies' runs in
  Rust), :mod:`.distributed` (sharding over Ray);
* results: :mod:`.runs` (run folders), :mod:`.results`, :mod:`.tables`,
  :mod:`.measure_tables`, :mod:`.paired` (paired differences), :mod:`.plots`, and the
  paper's own numbers, :mod:`.paper` and :mod:`.paper_tables`.

The names most users need are re-exported by :mod:`uavtrack` itself.
"""
