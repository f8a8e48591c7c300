"""The ``uavtrack`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import UavTrackError
from .report import cell_table
from .scoring import BUILTIN_POLICIES, run_builtin, summarize
from .specs import DISTANCES, TARGET_TYPES, episode_grid, resolve_towns

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


def _split(text: str, allowed: Sequence[str], what: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        raise argparse.ArgumentTypeError(
            f"invalid {what} {bad or text!r}; expected a comma list of {', '.join(allowed)}"
        )
    return items


def _run_policy(
    specs: list[dict[str, Any]], policy: str, threads: int, progress: bool, out: Path | None
) -> list[dict[str, Any]]:
    from tqdm import tqdm

    results: list[dict[str, Any]] = []
    batch = max(8, 4 * (threads or os.cpu_count() or 1))
    sink = (out / f"{policy}.episodes.jsonl").open("a") if out else None
    try:
        with tqdm(total=len(specs), desc=policy, unit="ep", disable=not progress) as bar:
            for start in range(0, len(specs), batch):
                chunk = run_builtin(specs[start : start + batch], policy, threads=threads)
                results.extend(chunk)
                if sink:
                    sink.writelines(json.dumps(r) + "\n" for r in chunk)
                    sink.flush()
                s = summarize(results)["overall"]
                bar.set_postfix(SR=f"{s['sr']:.2f}", ATF=f"{s['atf']:.0f}")
                bar.update(len(chunk))
    finally:
        if sink:
            sink.close()
    return results


def cmd_run_expert(args: argparse.Namespace) -> int:
    """Runs built-in policies over a grid of episodes and prints SR / ATF per cell."""
    groups = {"seen": resolve_towns("seen"), "unseen": resolve_towns("unseen")}
    if args.towns not in ("seen", "unseen", "all", "seen,unseen"):
        groups = {"custom": resolve_towns(args.towns)}
    elif args.towns in ("seen", "unseen"):
        groups = {args.towns: groups[args.towns]}
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {}
    for label, towns in groups.items():
        specs = episode_grid(towns, args.targets, args.distances, args.episodes_per_cell, args.seed)
        for policy in args.policies:
            t1 = time.perf_counter()
            results = _run_policy(specs, policy, args.threads, not args.no_progress, out)
            elapsed = time.perf_counter() - t1
            summary = summarize(results)
            steps = sum(r["steps"] for r in results)
            report[f"{label}/{policy}"] = {"towns": towns, "summary": summary, "seconds": elapsed}
            print(
                f"\n{policy} on {label} towns ({', '.join(towns)}): {len(results)} episodes, "
                f"{steps} steps in {elapsed:.1f} s ({steps / max(elapsed, 1e-9):,.0f} steps/s)"
            )
            print(cell_table(summary, args.targets, args.distances))
    if out:
        (out / "summary.json").write_text(json.dumps(report, indent=2))
        print(f"\nwrote {out / 'summary.json'}")
    return EXIT_OK


def cmd_towns(args: argparse.Namespace) -> int:
    """Lists the towns with their size and content."""
    from . import Town

    print(f"{'town':9} {'split':7} {'size (m)':>13} {'roads':>6} {'buildings':>9} {'obstacles':>9}")
    for name in resolve_towns("all"):
        t = Town(name)
        b = t.bounds
        split = "seen" if t.seen else "unseen"
        size = f"{b[2] - b[0]:.0f} x {b[3] - b[1]:.0f}"
        print(
            f"{name:9} {split:7} {size:>13} {len(t.roads()):>6} {len(t.buildings()):>9} "
            f"{len(t.obstacles()):>9}"
        )
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    """Writes the camera view (or a top-down map) of an episode's start as a PNG."""
    from PIL import Image

    from . import _core
    from .specs import sample_spec

    spec = sample_spec(args.town, args.seed, args.target, args.distance)
    if args.sun_altitude is not None:
        spec["weather"]["sun_altitude_angle"] = args.sun_altitude
    for key in ("fog_density", "precipitation"):
        value = getattr(args, key)
        if value is not None:
            spec["weather"][key] = value
    world = _core.World(json.dumps(spec))
    if args.topdown:
        image = world.render_topdown(args.size)
    else:
        image = world.render(args.native, args.antialias)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(out)
    print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}): {spec['instruction']}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``uavtrack`` command."""
    p = argparse.ArgumentParser(prog="uavtrack", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run-expert", help="run the expert / hover baselines and print SR, ATF")
    r.add_argument("--towns", default="all", help="seen, unseen, all, or a comma list of towns")
    r.add_argument(
        "--policies",
        default=["expert", "hover"],
        type=lambda s: _split(s, BUILTIN_POLICIES, "policies"),
        help="comma list of expert, perturbed, hover",
    )
    r.add_argument(
        "--targets", default=list(TARGET_TYPES), type=lambda s: _split(s, TARGET_TYPES, "targets")
    )
    r.add_argument(
        "--distances", default=list(DISTANCES), type=lambda s: _split(s, DISTANCES, "distances")
    )
    r.add_argument("--episodes-per-cell", type=int, default=20)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--threads", type=int, default=0, help="worker threads (0 = all cores)")
    r.add_argument("--out", help="directory for episodes.jsonl and summary.json")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run_expert)

    v = sub.add_parser("render", help="write the camera view of an episode start as a PNG")
    v.add_argument("--town", default="Town05")
    v.add_argument("--seed", type=int, default=0)
    v.add_argument("--target", default="vehicle", choices=TARGET_TYPES)
    v.add_argument("--distance", default="suitable", choices=DISTANCES)
    v.add_argument("--out", default="view.png")
    v.add_argument("--native", action="store_true", help="800x600 instead of the 224x224 frame")
    v.add_argument("--antialias", action="store_true", help="2x2 supersampling")
    v.add_argument("--topdown", action="store_true", help="a top-down map of the town instead")
    v.add_argument("--size", type=int, default=1024, help="side of the top-down map in pixels")
    v.add_argument("--sun-altitude", type=float, help="override the sampled sun altitude (deg)")
    v.add_argument("--fog-density", dest="fog_density", type=float, help="override fog (0-30)")
    v.add_argument("--precipitation", type=float, help="override rain (0-40)")
    v.set_defaults(func=cmd_render)

    t = sub.add_parser("towns", help="list the towns")
    t.set_defaults(func=cmd_towns)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (UavTrackError, ValueError) as e:
        print(f"uavtrack: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(e, ValueError) else EXIT_FAILURE
    except KeyboardInterrupt:
        print("uavtrack: interrupted; finished episodes are kept in --out", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
