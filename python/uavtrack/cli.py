"""The ``uavtrack`` command line."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .benchmark.protocol import CHOICES, PRESETS, START_READINGS, describe, resolve_protocol
from .benchmark.scoring import BUILTIN_POLICIES, run_builtin, summarize
from .benchmark.specs import DISTANCES, TARGET_TYPES, resolve_towns
from .benchmark.suites import SUITES
from .benchmark.tables import overall_table
from .errors import DamagedRunWarning, InvalidParameterError, PolicyRuntimeError, UavTrackError

# The dataset formats of `uavtrack collect` (uavtrack.data.FORMATS, without importing it).
DATASET_FORMATS: tuple[str, ...] = ("lerobot", "hdf5")

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_BROKEN_PIPE = 128 + 13  # as a process killed by SIGPIPE reports itself to the shell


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


def _protocol_args(p: argparse.ArgumentParser) -> None:
    """The protocol options shared by evaluate and run-expert (docs/PROTOCOL.md)."""
    g = p.add_argument_group("protocol", "the paper's readings that change scores")
    g.add_argument("--protocol", default="default", choices=PRESETS, help="preset (default)")
    g.add_argument("--fov", choices=CHOICES["fov"], help="target centre or whole box in view")
    g.add_argument(
        "--d-min",
        dest="d_min",
        type=_d_min,
        help="lower distance bound: metres for every category, 'nested' or 'banded'",
    )
    g.add_argument("--start", choices=tuple(START_READINGS), help="start-table reading")
    g.add_argument("--distractors", choices=CHOICES["distractors"])
    g.add_argument("--collisions", choices=CHOICES["collisions"])
    g.add_argument("--state", choices=CHOICES["state"], help="S_t per control step or tick")
    g.add_argument("--horizon", type=int, help="steps of a successful episode (paper: 500)")
    g.add_argument("--tolerance", type=int, help="untracked steps that are fatal (paper: 15)")
    g.add_argument(
        "--roads",
        choices=CHOICES["roads"],
        help="the towns' roads: CARLA's road networks (default) or the procedural grid",
    )


def _ray_arg(p: argparse.ArgumentParser, what: str) -> None:
    """``--ray [ADDRESS]``: a new local Ray cluster, ``auto`` or a cluster's address."""
    p.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help=f"{what}: a new local cluster without ADDRESS, 'auto' for the running one, or "
        "HOST:6379 (pip install 'uavtrack[ray]')",
    )


def _d_min(text: str) -> str | float:
    if text in ("nested", "banded"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid d_min {text!r}; expected metres, 'nested' or 'banded'"
        ) from None


def _protocol(args: argparse.Namespace) -> dict[str, Any]:
    """The protocol that the command line asks for."""
    fields = (
        *("fov", "d_min", "start", "distractors", "collisions", "state", "horizon", "tolerance"),
        "roads",
    )
    return resolve_protocol(args.protocol, **{f: getattr(args, f) for f in fields})


def cmd_run_expert(args: argparse.Namespace) -> int:
    """Runs built-in policies over the seen and unseen suites and prints SR / ATF per cell."""
    from .benchmark.suites import build_suite

    suites = {"seen": ("seen",), "unseen": ("unseen",), "all": ("seen", "unseen")}
    if args.towns not in suites:
        raise InvalidParameterError(
            f"invalid --towns {args.towns!r}; expected seen, unseen or all "
            "(uavtrack evaluate --towns selects single towns)"
        )
    protocol = _protocol(args)
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"protocol": protocol}
    for label in suites[args.towns]:
        episodes = build_suite(
            label,
            targets=args.targets,
            distances=args.distances,
            episodes_per_cell=args.episodes_per_cell,
            seed=args.seed,
            protocol=protocol,
        )
        specs = [e.spec for e in episodes]
        towns = sorted({s["town"] for s in specs})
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
            table = overall_table([(policy, summary)], policy, label, args.targets, args.distances)
            print("\n".join(table.markdown().splitlines()[2:]))
    print(f"\n{describe(protocol)}")
    if out:
        (out / "summary.json").write_text(json.dumps(report, indent=2))
        print(f"\nwrote {out / 'summary.json'}")
    return EXIT_OK


def cmd_collect(args: argparse.Namespace) -> int:
    """Collects expert episodes into a training dataset (docs/DATASETS.md)."""
    import shlex

    from .data import collect

    result = collect(
        args.out,
        towns=args.towns,
        episodes=args.episodes,
        frames=args.frames,
        mix=args.mix,
        seed=args.seed,
        formats=args.format,
        native=args.native,
        allow_unseen=args.allow_unseen,
        resume=args.resume,
        overwrite=args.overwrite,
        workers=args.workers or None,
        progress=not args.no_progress,
        protocol=_protocol(args),
        command=shlex.join(["uavtrack", *getattr(args, "argv", [])]),
        ray=args.ray,
        shared_out=args.shared_out,
    )
    print(
        f"{result['out']}: {result['episodes']} episodes, {result['frames']} frames "
        f"({result['new_frames']} new in {result['seconds']:.1f} s, "
        f"{result['frames_per_s']:,.0f} frames/s)"
    )
    return EXIT_OK


def cmd_towns(args: argparse.Namespace) -> int:
    """Lists the towns with their size and content."""
    import numpy as np

    from . import Town

    head = f"{'town':9} {'split':7} {'size (m)':>13} {'lanes (km)':>10}"
    print(f"{head} {'buildings':>9} {'obstacles':>9}")
    for name in resolve_towns("all"):
        t = Town(name, roads=args.roads)
        b = t.bounds
        split = "seen" if t.seen else "unseen"
        size = f"{b[2] - b[0]:.0f} x {b[3] - b[1]:.0f}"
        paths, _classes = t.lanes()
        km = sum(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in paths) / 1000
        print(
            f"{name:9} {split:7} {size:>13} {km:>10.1f} {len(t.buildings()):>9} "
            f"{len(t.obstacles()):>9}"
        )
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    """Writes the camera view (or a top-down map) of an episode's start as a PNG."""
    from PIL import Image

    from . import _core
    from .benchmark.specs import sample_spec

    spec = sample_spec(args.town, args.seed, args.target, args.distance, roads=args.roads)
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


def _interval(ci: list[float] | None, scale: float = 1.0) -> str:
    """`` [lo, hi]`` of an interval for a one-line summary; empty without one."""
    return "" if ci is None else f" [{scale * ci[0]:.1f}, {scale * ci[1]:.1f}]"


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluates a policy on a suite and prints the paper's tables."""
    from .benchmark.harness import evaluate

    results = evaluate(
        args.policy,
        args.suite,
        towns=resolve_towns(args.towns) if args.towns else None,
        targets=args.targets,
        distances=args.distances,
        episodes_per_cell=args.episodes_per_cell,
        quick=args.quick,
        seed=args.seed,
        batch=args.batch,
        out=args.out,
        run=args.run,
        resume=args.resume,
        overwrite=args.overwrite,
        device=args.device,
        threads=args.threads,
        warmup=args.warmup,
        videos=args.videos,
        outline=not args.no_outline,
        progress=not args.no_progress,
        protocol=_protocol(args),
        ray=args.ray,
    )
    s = results.summary
    t = s.get("throughput") or {}
    overall = s["overall"]
    print(
        f"\n{results.name} on {s['suite']}: {s['finished']}/{s['total']} episodes, "
        f"SR {100 * results.sr:.2f}%{_interval(overall.get('sr_ci'), 100)}, "
        f"ATF {results.atf:.2f}{_interval(overall.get('atf_ci'))} (95% intervals)"
    )
    if t.get("episodes"):
        print(
            f"this session: {t['episodes']} episodes, {t['steps']} steps in {t['seconds']:.1f} s "
            f"({t['episodes_per_minute']:.1f} episodes/min, {t['steps_per_second']:,.0f} steps/s, "
            f"batch {t['batch']})"
        )
    on_ray = t.get("ray")
    if on_ray and t.get("episodes"):
        print(
            f"on Ray ({on_ray['address']}): {on_ray['workers']} workers of "
            f"{on_ray['cpus_per_worker']} CPU, {on_ray['worker_deaths']} lost workers, "
            f"{on_ray['retried_chunks']} chunks run again"
        )
    invalid = sum(e["invalid_controls"] for e in results.episodes)
    if invalid:
        print(
            f"warning: {invalid} steps had invalid control (NaN, Inf or unreachable actions); "
            "they count as untracked"
        )
    bad_poses = sum(e.get("target_pose_invalid") or 0 for e in results.episodes)
    if bad_poses:
        print(
            f"warning: {bad_poses} target_pose predictions were NaN or Inf; target_pose_mae "
            "leaves them out (null where an episode has no finite one)"
        )
    print()
    print(results.markdown(per_town=False))
    print(
        f"\nwrote {results.run_dir}/: episodes.jsonl, summary.json, tables/ (overall, per "
        "town, slices, latency; .md, .csv, .tex), plots/ (cells.png, latency.png)"
        + (", videos/" if args.videos else "")
    )
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    """Sets several runs side by side in the paper's tables."""
    from .benchmark.paired import paired_table
    from .benchmark.results import EvaluationResults, display_names, summary_tables

    loaded = [EvaluationResults.load(r) for r in args.runs]
    names = display_names(loaded)
    runs = [(name, r.summary) for name, r in zip(names, loaded, strict=True)]
    if args.paper:
        from .benchmark.paper import paper_runs

        # Per-town paper rows only for the towns the runs cover, not every town of the suite.
        towns = {t for _, s in runs for t in s.get("by_town_cell", {})}
        runs = paper_runs({s["suite"] for _, s in runs}, towns) + runs
    tables = summary_tables(runs)  # refuses runs scored under different protocols
    paired = paired_table(
        [(name, r.summary["suite"], r.episodes) for name, r in zip(names, loaded, strict=True)]
    )
    if paired is not None:
        tables.append(paired)
    print("\n\n".join(t.markdown() for t in tables))
    if args.out:
        out = Path(args.out)
        for table in tables:
            table.write(out)
        print(f"\nwrote {len(tables)} tables to {out}/ as .md, .csv and .tex")
    return EXIT_OK


def cmd_prompts(args: argparse.Namespace) -> int:
    """Lists the 176 instructions with their split and group."""
    from .benchmark.prompts import all_prompts

    prompts = [p for p in all_prompts() if args.split in (None, p.split)]
    if args.json:
        from dataclasses import asdict

        print(json.dumps([asdict(p) for p in prompts], indent=1))
        return EXIT_OK
    print(f"{'split':9} {'group':8} {'target':10} {'distance':8} instruction")
    for p in prompts:
        print(f"{p.split:9} {p.group or '-':8} {p.target_type:10} {p.distance:8} {p.text}")
    counts = {s: sum(p.split == s for p in prompts) for s in ("seen", "zero-shot")}
    print(f"\n{len(prompts)} instructions: {counts['seen']} seen, {counts['zero-shot']} zero-shot")
    return EXIT_OK


def _model_command(module: str, handler: str) -> Any:
    """A handler of ``uavtrack.model`` (train, export), imported only when run: it needs torch."""
    import importlib

    try:
        return getattr(importlib.import_module(f"uavtrack.model.{module}"), handler)
    except ModuleNotFoundError as e:
        if e.name and e.name.split(".")[0] in ("torch", "safetensors", "onnxscript"):
            raise InvalidParameterError(
                f"this command needs {e.name}; install the training extra: "
                "pip install 'uavtrack[train]'"
            ) from e
        raise


def cmd_train(args: argparse.Namespace) -> int:
    """Trains the reference model from a config file (needs ``uavtrack[train]``)."""
    return int(_model_command("training", "cmd_train")(args))


def cmd_export(args: argparse.Namespace) -> int:
    """Exports a checkpoint to a contract-v1 ONNX file (needs ``uavtrack[train]``)."""
    return int(_model_command("export", "cmd_export")(args))


def version_text() -> str:
    """``uavtrack --version``: the installed package's version and the Rust core's."""
    from importlib.metadata import PackageNotFoundError, version

    from ._core import __version__ as core_version

    try:
        package = version("uavtrack")
    except PackageNotFoundError:  # a source tree on sys.path without installed metadata
        package = "unknown"
    return f"uavtrack {package} (core {core_version})"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``uavtrack`` command."""
    p = argparse.ArgumentParser(prog="uavtrack", description=__doc__)
    p.add_argument("--version", action="version", version=version_text())
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run-expert", help="run the expert / hover baselines and print SR, ATF")
    r.add_argument("--towns", default="all", help="the suites' towns: seen, unseen or all")
    r.add_argument(
        "--policies",
        default=["expert", "hover"],
        type=lambda s: _split(s, BUILTIN_POLICIES, "policies"),
        help="comma list of expert, perturbed, wander, hover",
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
    _protocol_args(r)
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
    v.add_argument("--roads", choices=CHOICES["roads"], help="road source (the protocol's default)")
    v.add_argument("--size", type=int, default=1024, help="side of the top-down map in pixels")
    v.add_argument("--sun-altitude", type=float, help="override the sampled sun altitude (deg)")
    v.add_argument("--fog-density", dest="fog_density", type=float, help="override fog (0-30)")
    v.add_argument("--precipitation", type=float, help="override rain (0-40)")
    v.set_defaults(func=cmd_render)

    e = sub.add_parser("evaluate", help="evaluate a policy (.onnx, vla, expert ...) on a suite")
    e.add_argument(
        "policy",
        help="an .onnx file (policy contract v1), vla (the bundled reference model), or a "
        "built-in: expert, hover, perturbed, wander",
    )
    e.add_argument("--suite", default="seen", choices=SUITES)
    e.add_argument("--towns", help="override the suite's towns: a comma list, seen or unseen")
    e.add_argument("--targets", default=None, type=lambda s: _split(s, TARGET_TYPES, "targets"))
    e.add_argument("--distances", default=None, type=lambda s: _split(s, DISTANCES, "distances"))
    e.add_argument(
        "--episodes-per-cell", type=int, help="episodes per cell (per prompt for zero-shot)"
    )
    e.add_argument("--quick", action="store_true", help="2 episodes per cell: about a minute")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--batch", type=int, default=1, help="N worlds per batched call (1 = latency)")
    e.add_argument("--out", default="results", help="base directory of runs")
    e.add_argument("--run", help="run name (default <policy>-<suite>[-quick])")
    e.add_argument("--resume", action="store_true", help="continue an interrupted run")
    e.add_argument("--overwrite", action="store_true", help="replace a previous run")
    e.add_argument("--device", default="cpu", choices=("cpu", "cuda", "tensorrt"))
    e.add_argument("--threads", type=int, default=0, help="worker threads (0 = all cores)")
    e.add_argument("--warmup", type=int, default=10, help="steps left out of the latency stats")
    e.add_argument("--videos", type=int, default=0, help="record the first N episodes as GIFs")
    e.add_argument(
        "--no-outline", action="store_true", help="videos without the target's box outlined"
    )
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    _ray_arg(e, "episodes sharded over Ray workers")
    _protocol_args(e)
    e.set_defaults(func=cmd_evaluate)

    rp = sub.add_parser(
        "report",
        help="set several runs side by side in the paper's tables, and each against the first "
        "of its suite on the same episodes",
    )
    rp.add_argument("runs", nargs="+", help="run directories (results/<run>)")
    rp.add_argument("--out", help="also write the tables here as .md, .csv and .tex")
    rp.add_argument(
        "--paper",
        action="store_true",
        help="add the paper's reported numbers (CARLA) as rows, per town and ablation too",
    )
    rp.set_defaults(func=cmd_report)

    pr = sub.add_parser("prompts", help="list the 176 instructions with split and group")
    pr.add_argument("--split", choices=("seen", "zero-shot"))
    pr.add_argument("--json", action="store_true", help="as JSON")
    pr.set_defaults(func=cmd_prompts)

    c = sub.add_parser("collect", help="collect expert episodes into a LeRobot v2.1 dataset")
    c.add_argument("--out", required=True, help="the dataset folder")
    c.add_argument(
        "--towns",
        default="seen",
        help="comma list of towns or seen (default); unseen needs --allow-unseen",
    )
    c.add_argument("--allow-unseen", action="store_true", help="allow the unseen (test) towns")
    size = c.add_mutually_exclusive_group(required=True)
    size.add_argument("--episodes", type=int, help="collect N episodes")
    size.add_argument("--frames", type=int, help="collect episodes until N frames")
    c.add_argument(
        "--mix", default="expert=0.22,perturbed=0.78", help="fraction of episodes per expert"
    )
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--format",
        default="lerobot",
        type=lambda s: ",".join(_split(s, DATASET_FORMATS, "format")),
        help=f"comma list of {', '.join(DATASET_FORMATS)}",
    )
    c.add_argument(
        "--native",
        action="store_true",
        help="also store the native 800x600 frames in the HDF5 files (the paper's resolution)",
    )
    c.add_argument("--workers", type=int, default=0, help="threads (0 = all cores)")
    c.add_argument("--resume", action="store_true", help="continue a collection in --out")
    c.add_argument("--overwrite", action="store_true", help="replace the collection in --out")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    _ray_arg(c, "episodes recorded on Ray workers, written here")
    c.add_argument(
        "--shared-out",
        action="store_true",
        help="with --ray: --out is a path every node sees; the workers write the videos and "
        "HDF5 files there themselves, this process the parquet and metadata",
    )
    _protocol_args(c)
    c.set_defaults(func=cmd_collect)

    t = sub.add_parser("towns", help="list the towns")
    t.add_argument("--roads", choices=CHOICES["roads"], help="road source (the protocol's default)")
    t.set_defaults(func=cmd_towns)

    tr = sub.add_parser("train", help="train the reference model from a config (needs [train])")
    tr.add_argument("config", help="a config file, e.g. configs/vla.toml")
    tr.add_argument("--out", help="the training folder (default runs/<name>)")
    tr.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    tr.add_argument(
        "--max-minutes", type=float, help="stop with a checkpoint after this long (resumable)"
    )
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train)

    ex = sub.add_parser("export", help="export a checkpoint to ONNX, contract v1 (needs [train])")
    ex.add_argument("checkpoint", help="a checkpoint .safetensors or a training folder")
    ex.add_argument("--out", default="model.onnx", help="the .onnx file to write")
    ex.add_argument("--raw-weights", action="store_true", help="export the raw, not EMA weights")
    ex.add_argument("--no-check", action="store_true", help="skip the torch/onnxruntime parity")
    ex.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    ex.set_defaults(func=cmd_export)
    return p


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Prints a damaged-file warning as one ``uavtrack: warning:`` line, others as usual."""
    if issubclass(category, DamagedRunWarning):
        print(f"uavtrack: warning: {message}", file=sys.stderr)
    else:
        _default_show(message, category, filename, lineno, file, line)


_default_show = warnings.showwarning


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for bad input, 1 for a failure)."""
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    previous, warnings.showwarning = warnings.showwarning, _show_warning
    try:
        return int(args.func(args))
    except UavTrackError as e:
        # uavtrack's own errors are the user's input (exit 2) or a policy's failure (exit 1);
        # anything else is a bug and keeps its traceback (exit 1).
        print(f"uavtrack: error: {e}", file=sys.stderr)
        if isinstance(e, PolicyRuntimeError):
            print("uavtrack: finished episodes are kept; rerun with --resume", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(e, ValueError) else EXIT_FAILURE
    except KeyboardInterrupt:
        print(
            "uavtrack: interrupted; finished episodes are kept (evaluate: --resume)",
            file=sys.stderr,
        )
        return 130
    except BrokenPipeError:
        # The reader went away (`uavtrack towns | head -1`): exit quietly as a shell tool does,
        # with stdout pointed at devnull so that the interpreter's final flush cannot fail.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    finally:
        warnings.showwarning = previous


if __name__ == "__main__":
    sys.exit(main())
