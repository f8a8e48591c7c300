"""Evaluation-harness benchmark: per-step overhead and throughput, peers in the same run.

Runs the full ``seen`` suite (20 episodes per cell) with the privileged expert and with a tiny
contract-compliant ONNX policy (``uavtrack.testing.constant_policy``, which renders the camera
every step), each in latency mode (batch 1) and with ``--batch 8``; the expert is also run by
the world's own loop in Rust (``run_builtin``), the peer that shows what the Python harness
costs. Writes its table into BENCHMARKS.md.

    python benchmarks/harness_bench.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sections import write_section  # noqa: E402

import uavtrack  # noqa: E402
from uavtrack import testing  # noqa: E402
from uavtrack.benchmark.suites import build_suite  # noqa: E402


def run(policy, out: Path, batch: int) -> dict:
    """One full seen-suite evaluation; returns its summary."""
    res = uavtrack.evaluate(
        policy, "seen", out=out, run=f"{Path(str(policy)).stem}-b{batch}", batch=batch,
        progress=False, overwrite=True,
    )  # fmt: skip
    return res.summary


def main() -> int:
    """Runs the benchmark and rewrites the harness section of BENCHMARKS.md."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        tiny = testing.constant_policy(
            out / "tiny.onnx", per_tick=(0.05, 0, 0, 0), name="tiny", noise=True, target_pose=True
        )
        specs = [e.spec for e in build_suite("seen")]
        t0 = time.perf_counter()
        uavtrack.run_builtin(specs, "expert", threads=1)
        rust_loop = time.perf_counter() - t0
        runs = {
            (name, batch): run(policy, out, batch)
            for name, policy in (("expert", "expert"), ("tiny ONNX", tiny))
            for batch in (1, 8)
        }
    rows = [
        "| run | episodes | steps | time (s) | episodes/min | peer | ratio |",
        "|---|---:|---:|---:|---:|---|---:|",
    ]
    steps = runs[("expert", 1)]["throughput"]["steps"]
    rust_rate = 60 * len(specs) / rust_loop
    rows.append(
        f"| expert, world's own loop in Rust (1 thread) | {len(specs)} | {steps} | "
        f"{rust_loop:.1f} | {rust_rate:,.0f} |  |  |"
    )
    for (name, batch), s in runs.items():
        t = s["throughput"]
        peer, ratio = "", ""
        if batch == 8:
            base = runs[(name, 1)]["throughput"]["episodes_per_minute"]
            peer, ratio = f"{name}, batch 1", f"{t['episodes_per_minute'] / base:.2f}x"
        elif name == "expert":
            peer, ratio = "world's own loop", f"{t['episodes_per_minute'] / rust_rate:.2f}x"
        rows.append(
            f"| {name}, batch {batch} | {t['episodes']} | {t['steps']} | {t['seconds']:.1f} | "
            f"{t['episodes_per_minute']:,.0f} | {peer} | {ratio} |"
        )
    lat = runs[("tiny ONNX", 1)]["latency"]
    timers = ("inference", "step", "overhead", "world")
    ms = {k: {q: 1e3 * lat[k][q] for q in ("mean_s", "p50_s", "p99_s")} for k in timers}
    lines = [
        "## Evaluation harness (`python benchmarks/harness_bench.py`)",
        "",
        f"Measured {date.today().isoformat()} on 2 cores, one run: the full `seen` suite "
        f"({len(specs)} episodes, 20 per cell) evaluated by `uavtrack.evaluate`. The tiny ONNX "
        "policy flies straight, so its episodes end early; it takes images, so every step "
        "renders a new 224x224 frame, while the built-in expert needs none.",
        "",
        *rows,
        "",
        f"Per step of the tiny ONNX policy in latency mode ({lat['steps']:,} steps, "
        f"{lat['warmup']} warm-up steps excluded): the policy's call (`policy.run`: the "
        "cached tokens and `session.run`) "
        f"{ms['inference']['mean_s']:.3f} ms mean, the whole step {ms['step']['mean_s']:.3f} ms; "
        f"harness overhead (everything but the policy's call) {ms['overhead']['mean_s']:.3f} ms "
        f"mean, p50 {ms['overhead']['p50_s']:.3f}, p99 {ms['overhead']['p99_s']:.3f} ms, of "
        f"which the world's step with rendering is {ms['world']['mean_s']:.3f} ms.",
        "",
        "Goal of <= 1 ms harness overhead per step: "
        + ("met." if ms["overhead"]["mean_s"] <= 1.0 else "not met."),
    ]
    write_section("harness", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
