"""Ray benchmark: episodes/min locally against a 2-CPU local Ray cluster, side by side.

Two workloads on the same suite: the built-in expert (no camera, about 30 ms an episode) and
a Python policy that asks for the camera and flies the expert's chunks ("expert + camera":
every step renders, as for a real visual policy, less the model's own inference). Each runs
locally in latency mode (batch 1, one core) and with batch 8 (2 threads), then on a new local
Ray cluster of 2 CPUs (2 workers of 1 CPU, batch 1 inside each). It also measures Ray's
per-call overhead (a no-op actor call's round trip, and an empty ``evaluate`` call), the
workers' start-up and the driver's serial cost per episode (writing it), and writes the
expected scaling from those numbers into BENCHMARKS.md.

    python benchmarks/ray_bench.py
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sections import write_section  # noqa: E402

import uavtrack  # noqa: E402
from uavtrack.benchmark.distributed import Worker  # noqa: E402
from uavtrack.benchmark.policy import PolicyBatch, PolicyInputs  # noqa: E402
from uavtrack.benchmark.results import RunWriter  # noqa: E402

CPUS = 2
CALLS = 300


class CameraExpert:
    """The expert's chunks, with the camera rendered every step (pickled to the workers)."""

    name = "expert-camera"
    inputs = PolicyInputs(images=True, privileged=True)

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, None]:
        """The expert's chunks; the frames are rendered, and not looked at."""
        assert batch.expert is not None and batch.images is not None
        return batch.expert("expert"), None


WORKLOADS: dict[str, tuple[Any, dict[str, Any]]] = {
    "expert": ("expert", {"suite": "seen"}),  # 120 episodes
    "expert + camera": (CameraExpert(), {"suite": "seen", "episodes_per_cell": 4}),  # 24
}


def _evaluate(policy: Any, out: Path, run: str, **kw: Any) -> dict[str, Any]:
    res = uavtrack.evaluate(policy, out=out, run=run, progress=False, overwrite=True, **kw)
    return res.summary["throughput"]


def _overhead(ray: Any) -> dict[str, float]:
    """Round trips of one worker actor: a no-op call and an empty evaluate chunk."""
    actor = (
        ray.remote(Worker)
        .options(num_cpus=1)
        .remote("builtin", "expert", None, device="cpu", threads=1, warmup=0)
    )
    ray.get(actor.pid.remote())
    out = {}
    for name, call in (
        ("noop", lambda: actor.pid.remote()),
        ("empty", lambda: actor.evaluate.remote([], 1)),
    ):
        for _ in range(20):
            ray.get(call())
        t0 = time.perf_counter()
        for _ in range(CALLS):
            ray.get(call())
        out[name] = (time.perf_counter() - t0) / CALLS
    ray.kill(actor)
    return out


def _driver_cost(run_dir: Path, tmp: Path) -> float:
    """Seconds per episode that the driver alone spends writing a finished episode."""
    episodes = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    timings = [json.loads(x) for x in (run_dir / "latency.jsonl").read_text().splitlines()]
    writer = RunWriter(tmp / "driver")
    tally = uavtrack._core.Summarizer()
    t0 = time.perf_counter()
    for e, t in zip(episodes, timings, strict=True):
        writer.write(e, t)
        tally.add(e)
    writer.close()
    return (time.perf_counter() - t0) / len(episodes)


def main() -> int:
    """Runs the benchmark and rewrites the ray section of BENCHMARKS.md."""
    import ray

    results: dict[str, dict[str, dict[str, Any]]] = {}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for name, (policy, kw) in WORKLOADS.items():
            results[name] = {
                "local, batch 1": _evaluate(policy, out, f"{name}-l1", batch=1, **kw),
                "local, batch 8": _evaluate(policy, out, f"{name}-l8", batch=8, **kw),
            }
        t0 = time.perf_counter()
        ray.init(address="local", num_cpus=CPUS, include_dashboard=False, logging_level="warning")
        cluster_start = time.perf_counter() - t0
        try:
            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
            for name, (policy, kw) in WORKLOADS.items():
                for batch in (1, 8):
                    results[name][f"Ray 2 x 1 CPU, batch {batch}"] = _evaluate(
                        policy, out, f"{name}-r{batch}", batch=batch, ray=True, **kw
                    )
            over = _overhead(ray)
        finally:
            ray.shutdown()
        driver = {name: _driver_cost(out / f"{name}-l1", out) for name in WORKLOADS}
    lines = _report(results, over, driver, cluster_start, load)
    write_section("ray", "\n".join(lines))
    print("\n".join(lines))
    return 0


def _report(
    results: dict[str, dict[str, dict[str, Any]]],
    over: dict[str, float],
    driver: dict[str, float],
    cluster_start: float,
    load: float,
) -> list[str]:
    ms = 1e3
    lines = [
        "## Scale out with Ray (`python benchmarks/ray_bench.py`)",
        "",
        f"Measured {date.today()}, one run, on this machine's {os.cpu_count()} cores, shared "
        f"with other work (load average {load:.1f} at the start: the figures vary between "
        "runs): each workload locally, then on a "
        f"new local Ray cluster of {CPUS} CPUs (`ray.init(num_cpus={CPUS})`, {CPUS} worker actors "
        "of 1 CPU each) on the same machine, `uavtrack.evaluate(..., ray=True)`. The time is "
        "the whole evaluation as the run folder records it (`summary.json` throughput), the "
        "workers' start-up included, the cluster's own start "
        f'({cluster_start:.1f} s, once) not. "expert + camera" is a Python policy that asks '
        "for the camera (every step renders) and flies the expert's chunks.",
        "",
        "| workload | run | episodes | steps | time (s) | episodes/min | vs local batch 1 |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, runs in results.items():
        base = runs["local, batch 1"]["episodes_per_minute"]
        for run, t in runs.items():
            lines.append(
                f"| {name} | {run} | {t['episodes']} | {t['steps']} | {t['seconds']:.1f} | "
                f"{t['episodes_per_minute']:,.0f} | {t['episodes_per_minute'] / base:.2f}x |"
            )
    ready = [
        max(t["ray"].get("ready_s") or [0.0])
        for runs in results.values()
        for r, t in runs.items()
        if "ray" in t
    ]
    lines += [
        "",
        f"Ray's costs, measured here: a no-op actor call round trip "
        f"{over['noop'] * ms:.2f} ms, an empty `evaluate` chunk (the episodes' path without "
        f"the episodes) {over['empty'] * ms:.2f} ms; the workers' start-up (processes, "
        f"imports, the policy loaded) {min(ready):.1f}-{max(ready):.1f} s per run; the "
        "driver's serial work per episode (writing its two lines, the tally) "
        + ", ".join(f"{n} {d * ms:.2f} ms" for n, d in driver.items())
        + ".",
        "",
        "Expected scaling: with `c` the per-episode cost on one core (local batch 1), `o` the "
        "per-call overhead over a chunk of `k` episodes (`k` = 2 at batch 1), `d` the driver's "
        "serial cost per episode and `S` the start-up, N workers of 1 CPU take about "
        "`S + E * max(d + o / k, (c + o / k) / N)` for E episodes, counting the whole round "
        "trip as the driver's too (an upper bound on its serial part): linear in N until the "
        "driver is the bottleneck at `N* = (c + o / k) / (d + o / k)` workers (Amdahl's serial "
        "fraction `(d + o / k) / (c + o / k)`), then flat. "
        "Network transfers between machines add to `o` (a finished episode is a few KB of "
        "JSON, its timings 24 bytes per step).",
        "",
        "| workload | c (ms / episode) | o / k (ms) | d (ms) | N* | "
        + " | ".join(f"episodes/min at N = {n}" for n in (1, 2, 8, 32))
        + " |",
        "|---|---:|---:|---:|---:|" + "---:|" * 4,
    ]
    for name, runs in results.items():
        t = runs["local, batch 1"]
        c = t["seconds"] / t["episodes"]
        ok = over["empty"] / 2
        d = driver[name]
        rates = [60.0 / max(d + ok, (c + ok) / n) for n in (1, 2, 8, 32)]
        lines.append(
            f"| {name} | {c * ms:.1f} | {ok * ms:.2f} | {d * ms:.2f} | "
            f"{(c + ok) / (d + ok):,.0f} | " + " | ".join(f"{r:,.0f}" for r in rates) + " |"
        )
    lines += [
        "",
        f"On this machine the Ray cluster and a local run share the same {os.cpu_count()} "
        "cores, so Ray can at best match local batch 8 (which already steps worlds on both) "
        "and double local batch 1; a chunk is 2 x batch episodes, so 24 episodes at batch 8 "
        "are 2 chunks of 16 and 8, one per worker, and the second worker idles half the run. "
        "The gain is the machines a cluster adds "
        "(`ray start --head` here, `ray start --address=HEAD:6379` on each other machine, "
        "then `uavtrack evaluate MODEL --ray auto`).",
    ]
    return lines


if __name__ == "__main__":
    sys.exit(main())
