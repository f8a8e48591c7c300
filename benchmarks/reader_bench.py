"""Training-reader benchmark: random-access samples/s of ``uavtrack.data``'s readers.

Collects 20 episodes at the paper's 500-step horizon (about 10,000 frames) into a LeRobot
v2.1 dataset and the HDF5 files beside it, then draws uniformly random rows (each a full
sample: the 4-frame history with black padding, state, instruction, action chunk, plan, P_t)
in each of the reader's video modes, beside the peer of one ``decode_mp4(path, [t-3 .. t])``
per sample (opening the file each time, as a naive data loader does), and with
``Hdf5Reader``. Writes its table into BENCHMARKS.md.

    python benchmarks/reader_bench.py [--episodes 20] [--samples 2000]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sections import write_section  # noqa: E402

from uavtrack.data import Hdf5Reader, LeRobotReader, collect  # noqa: E402
from uavtrack.data import lerobot as lr  # noqa: E402
from uavtrack.data.video import decode_mp4  # noqa: E402


def rate(fn, indices: np.ndarray) -> tuple[float, float]:
    """(samples/s, seconds) of fn over `indices`."""
    t0 = time.perf_counter()
    for i in indices:
        fn(int(i))
    dt = time.perf_counter() - t0
    return len(indices) / dt, dt


def main() -> int:
    """Runs the benchmark and rewrites the reader section of BENCHMARKS.md."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--dataset", type=Path, help="an existing collection (skips collecting)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.dataset or Path(tmp) / "ds"
        if args.dataset is None:
            collect(
                root,
                episodes=args.episodes,
                workers=os.cpu_count() or 1,
                formats="lerobot,hdf5",
            )
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        default = LeRobotReader(root)
        open_s = time.perf_counter() - t0
        n = len(default)
        idx = rng.integers(0, n, size=args.samples)
        decoded_gb = n * 224 * 224 * 3 / 1e9
        col_mb = sum(c.nbytes for c in default.columns.values()) / 1e6
        rows: list[tuple[str, float, str]] = []

        def naive(i: int) -> None:
            k, t = int(default.row_episode[i]), int(default.row_frame[i])
            decode_mp4(root / lr.video_path(k), list(range(max(0, t - 3), t + 1)))

        r, _ = rate(naive, idx[: max(200, args.samples // 4)])
        rows.append(("peer: `decode_mp4(path, [t-3..t])` per sample (opens the file)", r, "-"))
        window = LeRobotReader(root, video_mode="window")
        r, _ = rate(window.__getitem__, idx)
        rows.append(('`video_mode="window"`: seek to the keyframe, decode <= 5 frames', r, "-"))
        b = 32
        t0 = time.perf_counter()
        for s in range(args.samples // b):
            window.batch(idx[s * b : (s + 1) * b])
        r = (args.samples // b) * b / (time.perf_counter() - t0)
        rows.append((f"`window`, `batch()` of {b}", r, "-"))
        full = LeRobotReader(root, video_mode="episode", cache_bytes=2 * n * 224 * 224 * 3)
        rc, cold_s = rate(full.__getitem__, idx)
        rows.append(
            (
                f'`video_mode="episode"`, cold: the first {args.samples:,} samples, which '
                f"decode all {full.frames.decoded_episodes} episodes",
                rc,
                f"{full.frames.cached_bytes / 1e9:.2f} GB",
            )
        )
        rw, _ = rate(full.__getitem__, rng.integers(0, n, size=args.samples))
        rows.append(("`episode`, warm (every episode decoded)", rw, "same"))
        t0 = time.perf_counter()
        for s in range(args.samples // b):
            full.batch(idx[s * b : (s + 1) * b])
        r = (args.samples // b) * b / (time.perf_counter() - t0)
        rows.append((f"`episode`, warm, `batch()` of {b}", r, "same"))
        if (root / "hdf5").is_dir():
            hdf5 = Hdf5Reader(root)
            r, _ = rate(hdf5.__getitem__, idx)
            rows.append(("`Hdf5Reader` (lossless frames, gzip chunks of one frame)", r, "-"))
        maxrss_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    lines = [
        "## Training reader (`python benchmarks/reader_bench.py`)",
        "",
        f"Measured {date.today().isoformat()} on {os.cpu_count()} cores (one thread reads), "
        f"one run: a collection (LeRobot and HDF5) of {default.num_episodes} episodes at the "
        "500-step horizon, "
        f"{n:,} rows; {args.samples:,} uniformly random rows per line, each a full sample "
        "(4-frame history with black padding, state, instruction, chunk, plan, P_t). "
        f"Opening the dataset (all parquet columns into numpy, {col_mb:.0f} MB) took "
        f"{open_s:.2f} s. Decoded, the dataset's frames are {decoded_gb:.2f} GB; the default "
        f'`cache_bytes` of 1 GiB makes `video_mode="auto"` pick `{default.frames.mode}` here.',
        "",
        "| access | samples/s | decoded frames held |",
        "|---|---:|---:|",
        *(f"| {name} | {r:,.0f} | {mem} |" for name, r, mem in rows),
        "",
        f"Peak resident memory of the benchmark process: {maxrss_gb:.2f} GB.",
    ]
    write_section("reader", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
