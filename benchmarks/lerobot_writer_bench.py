"""Writer benchmark: the same recorded frames written by our LeRobot writer and by lerobot's own.

In one run: the core records N expert episodes once (not timed); their arrays go to ``.npy``
files; then the same frames are written as a LeRobot v2.1 dataset

* by ``uavtrack.data.LeRobotWriter`` exactly as ``uavtrack collect`` drives it (stage, the job
  that encodes the MP4 and writes the parquet and statistics, commit of the metadata), on one
  thread and on a pool of all cores (``collect``'s pipeline minus the recording);
* by lerobot 0.3.3's ``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` (PNG frames
  to disk, then its encoder, its statistics, ``datasets`` parquet), run by this script under
  the python of the throwaway venv of ``make verify-lerobot`` (lerobot is never imported
  here), with its default codec (SVT-AV1) and with H.264 swapped in for its encoder call.

Each side starts from the frames in memory (loaded from the ``.npy`` files before its timer)
and stops when the dataset is complete on disk. Writes its table into BENCHMARKS.md.

    make verify-lerobot   # once: builds build/verify-lerobot-venv
    python benchmarks/lerobot_writer_bench.py [--episodes 4]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
VENV_PYTHON = ROOT / "build/verify-lerobot-venv/bin/python"
ARRAYS = ("frames", "state", "action", "plan", "target_pose", "uav_pose", "tracked")
CAMERA = "observation.images.cam_high"


def _cpu() -> float:
    """CPU seconds of this process so far (all its threads, user and system)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _dir_bytes(root: Path, suffix: str) -> int:
    return sum(p.stat().st_size for p in root.rglob(f"*{suffix}"))


# ---- lerobot side (runs under the lerobot venv's python) ----------------------------------


def lerobot_child(src: Path, out: Path, codec: str, image_threads: int) -> None:
    """Writes the episodes in `src` with lerobot; prints a JSON line of the timing."""
    os.environ["HF_HUB_OFFLINE"] = "1"
    import lerobot.datasets.lerobot_dataset as lds
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if codec != "libsvtav1":  # lerobot's encoder call takes no codec: swap its default in
        original = lds.encode_video_frames

        def encode(*a: Any, **kw: Any) -> None:
            original(*a, vcodec=codec, **kw)

        lds.encode_video_frames = encode
    meta = json.loads((src / "episodes.json").read_text())
    features = {k: {**v, "shape": tuple(v["shape"])} for k, v in meta["features"].items()}
    episodes = []
    for k in range(len(meta["instructions"])):
        episodes.append({a: np.load(src / f"{k}_{a}.npy") for a in ARRAYS})
    t0, c0 = time.perf_counter(), _cpu()
    ds = LeRobotDataset.create(
        "uavtrack/bench", fps=5, features=features, root=out, image_writer_threads=image_threads
    )
    frames = 0
    for ep, task in zip(episodes, meta["instructions"], strict=True):
        for t in range(ep["frames"].shape[0]):
            ds.add_frame(
                {
                    CAMERA: ep["frames"][t],
                    "observation.state": ep["state"][t],
                    "observation.target_pose": ep["target_pose"][t],
                    "observation.uav_pose": ep["uav_pose"][t],
                    "action": ep["action"][t],
                    "action.plan": ep["plan"][t],
                    "tracked": np.asarray([bool(ep["tracked"][t])]),
                },
                task=task,
            )
            frames += 1
        ds.save_episode()
    ds.stop_image_writer()
    seconds, cpu = time.perf_counter() - t0, _cpu() - c0
    info = json.loads((out / "meta/info.json").read_text())
    print(
        json.dumps(
            {
                "seconds": seconds,
                "cpu": cpu,
                "frames": frames,
                "video": info["features"][CAMERA].get("info", {}),
                "video_bytes": _dir_bytes(out, ".mp4"),
            }
        )
    )


# ---- our side ------------------------------------------------------------------------------


def ours(episodes: list[Any], out: Path, workers: int) -> tuple[float, float]:
    """(wall, CPU) seconds to write `episodes` with LeRobotWriter as collect drives it."""
    from uavtrack.data import LeRobotWriter

    t0, c0 = time.perf_counter(), _cpu()
    w = LeRobotWriter()
    w.open(out, 0)
    with ThreadPoolExecutor(workers) as pool:
        jobs = [pool.submit(w.stage(ep)) for ep in episodes]
        for j in jobs:
            w.commit(j.result())
    w.close()
    return time.perf_counter() - t0, _cpu() - c0


def main() -> int:
    """Records, writes both ways, rewrites the lerobot-writer section of BENCHMARKS.md."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved runs of each writer")
    ap.add_argument("--lerobot-child", nargs=4, metavar=("SRC", "OUT", "CODEC", "THREADS"))
    ap.add_argument("--venv-python", type=Path, default=VENV_PYTHON)
    args = ap.parse_args()
    if args.lerobot_child:
        src, out, codec, threads = args.lerobot_child
        lerobot_child(Path(src), Path(out), codec, int(threads))
        return 0
    if not args.venv_python.exists():
        print(f"{args.venv_python} missing: run `make verify-lerobot` once first", file=sys.stderr)
        return 2

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sections import write_section

    from uavtrack.data import LeRobotReader, make_config, plan_episodes, record_episodes
    from uavtrack.data import lerobot as lr
    from uavtrack.data.collect import _episode
    from uavtrack.data.video import VIDEO_OPTIONS

    cores = os.cpu_count() or 1
    config = make_config(episodes=args.episodes)
    planned = plan_episodes(config, 0, args.episodes)
    recs = record_episodes([p["spec"] for p in planned], [p["source"] for p in planned], cores)
    episodes, offset = [], 0
    for k, (p, r) in enumerate(zip(planned, recs, strict=True)):
        r["key"], r["source"] = p["key"], p["source"]
        episodes.append(_episode(k, offset, r))
        offset += episodes[-1].length
    frames = offset
    results: list[tuple[str, float, int, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        src = t / "npy"
        src.mkdir()
        for ep in episodes:
            for a in ARRAYS:
                np.save(src / f"{ep.episode_index}_{a}.npy", getattr(ep, a))
        fts = lr.features()
        for k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            fts.pop(k)
        fts[CAMERA] = {k: v for k, v in fts[CAMERA].items() if k != "info"}
        (src / "episodes.json").write_text(
            json.dumps({"features": fts, "instructions": [e.instruction for e in episodes]})
        )
        codec_ours = "H.264 (libx264 " + ", ".join(f"{k}={v}" for k, v in VIDEO_OPTIONS.items())
        codec_ours += ", 1 thread per episode)"
        runs: dict[str, list[float]] = {}
        cpus: dict[str, list[float]] = {}
        video: dict[str, tuple[int, str]] = {}
        configs = [("ours", 1, ""), ("ours", cores, "")] + [
            ("lerobot", threads, codec)
            for codec, threads in (("libsvtav1", 0), ("libsvtav1", 4), ("h264", 0))
        ]
        for rep in range(args.repeats):  # interleaved, so that the machine's load hits all
            for side, threads, codec in configs:
                out = t / f"{side}-{threads}-{codec}-{rep}"
                if side == "ours":
                    name = f"uavtrack `LeRobotWriter`, {threads} thread{'s' * (threads > 1)}"
                    s, cpu = ours(episodes, out, threads)
                    video[name] = (_dir_bytes(out, ".mp4"), codec_ours)
                else:
                    what = "its default codec" if codec == "libsvtav1" else "h264 swapped in"
                    name = (
                        f"lerobot 0.3.3 `create`/`add_frame`/`save_episode`, {what}, "
                        f"`image_writer_threads={threads}`"
                    )
                    cmd = [str(args.venv_python), __file__, "--lerobot-child"]
                    cmd += [str(src), str(out), codec, str(threads)]
                    p = subprocess.run(cmd, check=True, capture_output=True, text=True)
                    r = json.loads(p.stdout.strip().splitlines()[-1])
                    assert r["frames"] == frames
                    s, cpu = r["seconds"], r["cpu"]
                    v = r["video"]
                    video[name] = (
                        r["video_bytes"],
                        f"{v.get('video.codec', codec)} (`encode_video_frames` defaults: g=2, "
                        f"crf=30, pix_fmt {v.get('video.pix_fmt', 'yuv420p')}; a PNG per frame "
                        "first)",
                    )
                runs.setdefault(name, []).append(s)
                cpus.setdefault(name, []).append(cpu)
                if rep == 0:
                    LeRobotReader(out)[frames - 1]  # every dataset written reads back
                shutil.rmtree(out)
        results = [(name, float(np.median(v)), min(v), max(v)) for name, v in runs.items()]
        cpu_s = {name: float(np.median(v)) for name, v in cpus.items()}
    names = [r[0] for r in results]
    best = {name: lo for name, _, lo, _ in results}
    med = {name: m for name, m, _, _ in results}
    o1, on, lero = names[0], names[1], names[2]

    def ratio(d: dict[str, float], a: str, b: str) -> float:
        return d[b] / d[a]

    lines = [
        "## LeRobot writer: ours vs lerobot's (`python benchmarks/lerobot_writer_bench.py`)",
        "",
        f"Measured {date.today().isoformat()} on {cores} cores shared with other jobs "
        f"(load average {os.getloadavg()[0]:.1f} at the end), one run of {args.repeats} "
        f"interleaved repeats of each writer: {args.episodes} episodes at the 500-step horizon "
        f"({frames:,} frames, 224x224) recorded once by the core (not timed), then written as "
        "a LeRobot v2.1 dataset each way from the same arrays in memory until the dataset is "
        "complete on disk: video, parquet, statistics and metadata. Ours is `collect`'s "
        "writer path without the recording; lerobot's runs in its own venv (lerobot 0.3.3, "
        "PyAV from its requirements), and each dataset it wrote was read back by "
        "`LeRobotReader`. Wall time varies with the machine's load, so the table gives the "
        "median and the best run, and the CPU time of the writing process (all threads), "
        "which the load does not inflate.",
        "",
        "| writer | frames/s (median) | frames/s (best) | frames per CPU-s | video KiB/frame "
        "| video |",
        "|---|---:|---:|---:|---:|---|",
        *(
            f"| {name} | {frames / med[name]:,.0f} | {frames / best[name]:,.0f} | "
            f"{frames / cpu_s[name]:,.0f} | {video[name][0] / 1024 / frames:.1f} | "
            f"{video[name][1]} |"
            for name in names
        ),
        "",
        f"Ours on one thread against lerobot's default writer: {ratio(med, o1, lero):.1f}x in "
        f"median wall time, {ratio(best, o1, lero):.1f}x best against best, "
        f"{ratio(cpu_s, o1, lero):.1f}x in CPU time; with {cores} threads "
        f"{ratio(med, on, lero):.1f}x / {ratio(best, on, lero):.1f}x (wall). The goal of at "
        "least 5x is "
        + (
            "met in every measure."
            if min(ratio(med, o1, lero), ratio(best, o1, lero), ratio(cpu_s, o1, lero)) >= 5
            else "not met in every measure (see the ratios)."
        )
        + " lerobot's `add_frame` writes every frame as a PNG (synchronously without an "
        "image-writer pool), `save_episode` reads them back to encode (SVT-AV1 runs its own "
        "threads) and computes its statistics; ours encodes from memory, one encoder thread "
        "per episode, so its multi-thread row gains only where a core is free.",
    ]
    write_section("lerobot-writer", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
