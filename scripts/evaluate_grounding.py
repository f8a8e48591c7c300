"""Evaluate the modular policy (the servo on a grounding head's pose) on an evaluation suite.

    python scripts/evaluate_grounding.py runs/grounding-v4 --suite seen [--coast 5] [--batch 8]

The head is chosen on validation episodes before this runs (docs/GROUNDING.md); the suite is
flown once, for the report. The run folder (``results/<name>-<suite>``, resumable) gets the
harness's usual tables and plots.
"""

from __future__ import annotations

import argparse

import torch

import uavtrack
from uavtrack.benchmark.servo import ServoPolicy
from uavtrack.model.grounding_training import GroundingPolicy


def main() -> None:
    """Evaluates ``ServoPolicy(pose=GroundingPolicy(RUN), coast=K)`` on the suite."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("--suite", default="seen")
    ap.add_argument("--coast", type=int, default=5)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--out", default="results")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(2)
    policy = ServoPolicy(pose=GroundingPolicy(a.run), coast=a.coast)
    res = uavtrack.evaluate(
        policy, a.suite, batch=a.batch, out=a.out, resume=True, progress=not a.no_progress
    )
    s = res.summary["overall"]
    lo, hi = (100 * v for v in s["sr_ci"])
    alo, ahi = s["atf_ci"]
    print(
        f"{policy.name} on {a.suite}: SR {100 * s['sr']:.1f}% [{lo:.1f}, {hi:.1f}], "
        f"ATF {s['atf']:.1f} [{alo:.1f}, {ahi:.1f}] ({s['episodes']} episodes)"
    )
    print(res.markdown())


if __name__ == "__main__":
    main()
