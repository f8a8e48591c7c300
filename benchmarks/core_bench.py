"""Runs the core's criterion benchmarks and writes their table into BENCHMARKS.md.

Every figure is paired with a peer measured in the same run (these machines are shared and
noisy, so only ratios are comparable across runs):

    python benchmarks/core_bench.py            # run cargo bench, then write the table
    python benchmarks/core_bench.py --no-run   # only rewrite the table from target/criterion
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sections import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CRITERION = Path(os.environ.get("CARGO_TARGET_DIR") or ROOT / "target") / "criterion"

# (row label, benchmark id, peer id, unit label)
ROWS = [
    (
        "actor tick, 50 actors",
        "world_tick/actors_only",
        "world_tick/actors_and_removed_body_writes",
        "ticks/s",
    ),
    (
        "actor tick + the rapier body writes removed in item 15 (peer)",
        "world_tick/actors_and_removed_body_writes",
        None,
        "ticks/s",
    ),
    (
        "world tick: actors + UAV (shape casts) + scoring",
        "world_tick/actors_uav_and_scoring",
        "world_tick/actors_only",
        "ticks/s",
    ),
    (
        "visibility check, rapier BVH",
        "visibility/bvh_query_pipeline",
        "visibility/brute_force_static_scene",
        "checks/s",
    ),
    (
        "visibility check, brute force (peer)",
        "visibility/brute_force_static_scene",
        None,
        "checks/s",
    ),
    (
        "actor queries of a step, linear scan with sphere pre-test",
        "actor_queries/scan",
        "actor_queries/bvh_refit_every_tick",
        "steps/s",
    ),
    (
        "actor queries of a step, rapier pipeline over actor colliders refreshed per tick (peer)",
        "actor_queries/bvh_refit_every_tick",
        None,
        "steps/s",
    ),
    (
        "actor queries alone, rapier pipeline (no refresh)",
        "actor_queries/bvh_queries_only",
        "actor_queries/scan_queries_only",
        "steps/s",
    ),
    ("actor queries alone, scan (peer)", "actor_queries/scan_queries_only", None, "steps/s"),
    (
        "bare parry BVH refit of the 50 boxes alone, no queries",
        "actor_queries/bare_bvh_refit_only",
        "actor_queries/scan",
        "steps/s",
    ),
    ("expert evaluation, 1 thread", "closed_loop/episodes_expert_1_threads", None, "steps/s"),
    (
        "expert evaluation, 2 threads",
        "closed_loop/episodes_expert_2_threads",
        "closed_loop/episodes_expert_1_threads",
        "steps/s",
    ),
    (
        "hover evaluation, 2 threads",
        "closed_loop/episodes_hover_2_threads",
        "closed_loop/episodes_expert_2_threads",
        "steps/s",
    ),
    ("VecWorld expert steps, 1 thread", "closed_loop/vecworld_expert_1_threads", None, "steps/s"),
    (
        "VecWorld expert steps, 2 threads",
        "closed_loop/vecworld_expert_2_threads",
        "closed_loop/vecworld_expert_1_threads",
        "steps/s",
    ),
]


def rate(bench_id: str) -> float:
    """Elements per second of a criterion benchmark (mean time)."""
    d = CRITERION / bench_id / "new"
    mean_ns = json.loads((d / "estimates.json").read_text())["mean"]["point_estimate"]
    meta = json.loads((d / "benchmark.json").read_text())
    elements = (meta.get("throughput") or {}).get("Elements", 1)
    return elements / (mean_ns * 1e-9)


def table() -> str:
    """The Markdown section for BENCHMARKS.md."""
    cpu = platform.processor() or platform.machine()
    lines = [
        "## Core engine (criterion, `cargo bench -p uavtrack_core --bench core`)",
        "",
        f"Measured {date.today().isoformat()} on {os.cpu_count()} cores ({cpu}). A step is one "
        "observation: 5 control ticks of all 50 actors and the UAV, then visibility and scoring; "
        "expert steps include the expert's 25-tick plan. An actor-query step is the UAV's "
        "point test and ball sweep against the 50 actors after each of 5 ticks plus the 9 "
        "visibility rays, replayed from 40 steps of an expert episode. The ratio column "
        "compares each row with its peer from the same run.",
        "",
        "| benchmark | rate | peer | ratio |",
        "|---|---:|---|---:|",
    ]
    for label, bench, peer, unit in ROWS:
        r = rate(bench)
        if peer:
            ratio = f"{r / rate(peer):.2f}x"
            peer_name = next(lab for lab, b, _, _ in ROWS if b == peer)
        else:
            ratio, peer_name = "", ""
        lines.append(f"| {label} | {r:,.0f} {unit} | {peer_name} | {ratio} |")
    goal = rate("closed_loop/episodes_expert_2_threads")
    lines += [
        "",
        f"Goal of >= 20,000 expert steps/s on 2 threads without rendering: "
        f"{'met' if goal >= 20_000 else 'NOT met'} ({goal:,.0f} steps/s).",
    ]
    return "\n".join(lines)


def main() -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--no-run", action="store_true", help="do not run cargo bench")
    args = p.parse_args()
    if not args.no_run:
        cmd = ["cargo", "bench", "-p", "uavtrack_core", "--bench", "core"]
        subprocess.run(cmd, cwd=ROOT, check=True)
    section = table()
    write_section("core", section)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
