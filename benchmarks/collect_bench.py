"""Dataset-collection benchmark: frames/s of ``uavtrack collect`` and the camera storage choice.

Part 1 collects 20 episodes at the paper's 500-step horizon (about 10,000 frames) into a
LeRobot v2.1 dataset with all cores, beside the core's recording alone (the same episodes,
nothing written), the peer that shows what encoding and writing cost.

Part 2 stores the frames of the first 4 episodes each way a LeRobot v2.1 camera can be stored
(an MP4 per episode in H.264 or AV1 through PyAV, or PNG images embedded in the parquet
rows) and measures the size per frame, the encoding rate on one thread, the rate of random
4-frame history reads (frames t-3 .. t at random t, each read opening its file as a data
loader does) and the mean absolute error of the decoded pixels. Writes both tables into
BENCHMARKS.md.

    python benchmarks/collect_bench.py
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import date
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sections import write_section  # noqa: E402

from uavtrack.data import collect, make_config, plan_episodes, record_episodes  # noqa: E402
from uavtrack.data.video import VIDEO_OPTIONS, decode_mp4, encode_mp4  # noqa: E402

EPISODES = 20
READS = 200


def _collect(tmp: Path, workers: int) -> tuple[dict, dict, float]:
    config = make_config(episodes=EPISODES)
    planned = plan_episodes(config, 0, EPISODES)
    t0 = time.perf_counter()
    record_episodes([p["spec"] for p in planned], [p["source"] for p in planned], workers)
    record_only = time.perf_counter() - t0
    r = collect(tmp / "ds", episodes=EPISODES, workers=workers)
    both = collect(tmp / "both", episodes=EPISODES, workers=workers, formats="lerobot,hdf5")
    return r, both, r["frames"] / record_only


def _video(
    name: str, codec: str, options: dict[str, str]
) -> tuple[str, Callable[[np.ndarray, Path], None], Callable[[Path, list[int]], np.ndarray]]:
    def write(frames: np.ndarray, path: Path) -> None:
        encode_mp4(frames, path, 5, codec=codec, options=options)

    def read(path: Path, idx: list[int]) -> np.ndarray:
        return decode_mp4(path, idx)

    return name, write, read


def _png_write(frames: np.ndarray, path: Path) -> None:
    blobs = []
    for f in frames:
        b = io.BytesIO()
        Image.fromarray(f).save(b, format="png", compress_level=1)  # LeRobot's image writer
        blobs.append(b.getvalue())
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"image": pa.array(blobs, pa.binary())}), path)


def _png_read(path: Path, idx: list[int]) -> np.ndarray:
    import pyarrow.parquet as pq

    col = pq.read_table(path, columns=["image"])["image"]
    return np.stack(
        [np.asarray(Image.open(io.BytesIO(col[i].as_py())).convert("RGB")) for i in idx]
    )


def _storage(tmp: Path) -> list[dict]:
    config = make_config(episodes=4)
    planned = plan_episodes(config, 0, 4)
    recs = record_episodes([p["spec"] for p in planned], [p["source"] for p in planned], 0)
    episodes = [r["frames"] for r in recs]
    ways = [
        _video("H.264 veryfast CRF 23, GOP 2, no MB-tree (chosen)", "libx264", VIDEO_OPTIONS),
        _video(
            "H.264 veryfast CRF 23, GOP 2, MB-tree (x264's default; not deterministic)",
            "libx264",
            {**VIDEO_OPTIONS, "mbtree": "1"},
        ),
        _video(
            "H.264 ultrafast CRF 23, GOP 2", "libx264", {**VIDEO_OPTIONS, "preset": "ultrafast"}
        ),
        _video(
            "AV1 (SVT) preset 10 CRF 30, GOP 2 (LeRobot's default codec)",
            "libsvtav1",
            {"preset": "10", "crf": "30", "g": "2"},
        ),  # fmt: skip
        ("PNG images in parquet (lossless)", _png_write, _png_read),
    ]
    rng = np.random.default_rng(0)
    rows = []
    for name, write, read in ways:
        paths = [tmp / f"{len(rows)}_{k}.bin" for k in range(len(episodes))]
        t0 = time.perf_counter()
        for frames, p in zip(episodes, paths, strict=True):
            write(frames, p)
        enc = time.perf_counter() - t0
        n = sum(len(f) for f in episodes)
        size = sum(p.stat().st_size for p in paths)
        picks = [(int(k), int(t)) for k, t in zip(
            rng.integers(0, len(episodes), READS), rng.integers(3, 1 << 30, READS), strict=True
        )]  # fmt: skip
        picks = [(k, 3 + t % (len(episodes[k]) - 3)) for k, t in picks]
        t0 = time.perf_counter()
        err = 0.0
        for k, t in picks:
            got = read(paths[k], [t - 3, t - 2, t - 1, t])
            err += float(np.abs(got.astype(np.int16) - episodes[k][t - 3 : t + 1]).mean())
        dec = time.perf_counter() - t0
        rows.append(
            {
                "name": name,
                "kib_per_frame": size / n / 1024,
                "encode_fps": n / enc,
                "reads_per_s": READS / dec,
                "mae": err / READS,
                "frames": n,
            }
        )
    return rows


def main() -> int:
    """Runs the benchmark and rewrites the collect section of BENCHMARKS.md."""
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        r, both, record_fps = _collect(Path(tmp), workers)
        rows = _storage(Path(tmp))
    raw = 224 * 224 * 3 / 1024
    lines = [
        "## Dataset collection (`python benchmarks/collect_bench.py`)",
        "",
        f"Measured {date.today()} on {workers} cores. `uavtrack collect --episodes {EPISODES}` "
        "(paper horizon, default mix, all cores): render + step + expert in the core, H.264 "
        "encoding, parquet and statistics, written as LeRobot v2.1. The peer records the same "
        "episodes in the core alone and writes nothing.",
        "",
        "| run | frames | seconds | frames/s |",
        "|---|---:|---:|---:|",
        f"| collect, LeRobot v2.1 | {r['frames']:,} | {r['seconds']:.1f} | "
        f"{r['frames_per_s']:,.0f} |",
        f"| collect, LeRobot v2.1 and HDF5 | {both['frames']:,} | {both['seconds']:.1f} | "
        f"{both['frames_per_s']:,.0f} |",
        f"| recording alone (peer) | {r['frames']:,} | {r['frames'] / record_fps:.1f} | "
        f"{record_fps:,.0f} |",
        "",
        f"Goal of >= 500 frames/s on 2 cores: {'met' if r['frames_per_s'] >= 500 else 'missed'} "
        f"({r['frames_per_s']:,.0f} frames/s; 900K frames in "
        f"{900_000 / r['frames_per_s'] / 60:.0f} min).",
        "",
        f"Camera storage, the {rows[0]['frames']:,} frames of 4 episodes (raw: {raw:.0f} KiB a "
        f"frame); reads are {READS} random 4-frame histories, each opening its file.",
        "",
        "| storage | KiB / frame | encode frames/s (1 thread) | history reads / s | MAE (0-255) |",
        "|---|---:|---:|---:|---:|",
        *(
            f"| {x['name']} | {x['kib_per_frame']:.1f} | {x['encode_fps']:,.0f} | "
            f"{x['reads_per_s']:,.0f} | {x['mae']:.2f} |"
            for x in rows
        ),
    ]
    write_section("collect", "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
