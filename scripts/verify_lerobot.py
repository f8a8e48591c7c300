"""``make verify-lerobot``: lerobot 0.3.3 loads a uavtrack collection, and agrees with our reader.

Run in a virtual environment holding lerobot 0.3.3 and uavtrack (the Makefile target builds
one under ``build/verify-lerobot-venv``); slow, and not part of the test run. It

1. collects a small dataset with ``uavtrack collect`` (the CLI, in a subprocess);
2. loads it with ``LeRobotDataset(repo_id, root=DIR, video_backend="pyav",
   delta_timestamps={camera: [-0.6, -0.4, -0.2, 0.0]})``, the hub off;
3. checks the length, the fps, the features and the tasks against ``meta/info.json``;
4. reads every row with lerobot and with :class:`uavtrack.data.LeRobotReader` and compares
   them: the table columns (state, action, action.plan, P_t, UAV pose, tracked, indices,
   timestamp) bit for bit, the task string, the padding masks, and the 4-frame history: the
   frames lerobot does not pad equal ours pixel for pixel (lerobot's float32 in [0, 1] times
   255 is an exact integer), lerobot's padded frames are copies of the episode's first frame
   where ours are black (the harness's history);
5. prints a report and exits 1 on any disagreement.

    python scripts/verify_lerobot.py --out build/verify-lerobot-ds [--episodes 4] [--horizon 40]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402

CAMERA = "observation.images.cam_high"
HISTORY = [-0.6, -0.4, -0.2, 0.0]
# lerobot key -> our sample key.
COLUMNS = {
    "observation.state": "state",
    "observation.target_pose": "target_pose",
    "observation.uav_pose": "uav_pose",
    "action": "actions",
    "action.plan": "plan",
    "tracked": "tracked",
    "timestamp": "timestamp",
    "frame_index": "frame_index",
    "episode_index": "episode_index",
    "index": "index",
    "task_index": "task_index",
}


def main() -> int:
    """Collects, loads with lerobot and with our reader, compares; 0 when they agree."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/verify-lerobot-ds"))
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--horizon", type=int, default=40)
    args = ap.parse_args()

    cmd = [
        sys.executable, "-m", "uavtrack", "collect", "--out", str(args.out),
        "--episodes", str(args.episodes), "--horizon", str(args.horizon),
        "--mix", "expert=0.5,perturbed=0.5", "--overwrite", "--no-progress",
    ]  # fmt: skip
    print("$", " ".join(cmd[2:]))
    subprocess.run(cmd, check=True)

    import lerobot
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    import uavtrack
    from uavtrack.data import LeRobotReader

    problems: list[str] = []

    def check(ok: bool, what: str) -> None:
        if not ok:
            problems.append(what)

    t0 = time.perf_counter()
    ds = LeRobotDataset(
        "uavtrack/verify",
        root=args.out,
        video_backend="pyav",
        delta_timestamps={CAMERA: HISTORY},
    )
    open_lerobot = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours = LeRobotReader(args.out)
    open_ours = time.perf_counter() - t0
    print(
        f"lerobot {lerobot.__version__ if hasattr(lerobot, '__version__') else '0.3.3'}, "
        f"torch {torch.__version__}, uavtrack {uavtrack.__version__}; "
        f"video backend {ds.video_backend}, HF_HUB_OFFLINE={os.environ['HF_HUB_OFFLINE']}"
    )
    print(f"LeRobotDataset: {ds.num_episodes} episodes, {len(ds)} frames, fps {ds.fps}")
    print(f"LeRobotReader : {ours!r}")
    check(len(ds) == len(ours) == ours.info["total_frames"], "lengths differ")
    check(ds.num_episodes == ours.num_episodes, "episode counts differ")
    check(ds.fps == ours.fps == 5, "fps differ")
    check(set(ds.features) == set(ours.info["features"]), "features differ")
    check(ds.meta.video_keys == [CAMERA], f"video keys {ds.meta.video_keys}")
    check(
        [ds.meta.tasks[i] for i in range(len(ds.meta.tasks))] == ours.tasks,
        "tasks differ",
    )
    print(f"features: {', '.join(ds.features)}")

    rows = padded_rows = padded_frames = frames_compared = 0
    t_lerobot = t_ours = 0.0
    for i in range(len(ds)):
        t0 = time.perf_counter()
        item = ds[i]
        t_lerobot += time.perf_counter() - t0
        t0 = time.perf_counter()
        s = ours[i]
        t_ours += time.perf_counter() - t0
        rows += 1
        for lk, ok in COLUMNS.items():
            a = item[lk].numpy() if isinstance(item[lk], torch.Tensor) else np.asarray(item[lk])
            b = ours.columns[ok][i]
            if a.dtype != b.dtype or a.reshape(b.shape).tobytes() != b.tobytes():
                problems.append(f"row {i}: {lk} differs ({a.dtype} vs {b.dtype})")
        check(item["task"] == s["instruction"], f"row {i}: task differs")
        x = item[CAMERA]  # [4, 3, H, W] float32 in [0, 1]
        check(tuple(x.shape) == (4, 3, 224, 224), f"row {i}: lerobot frames {tuple(x.shape)}")
        scaled = x.numpy() * 255.0
        px = np.rint(scaled)
        check(float(np.abs(scaled - px).max()) < 1e-3, f"row {i}: lerobot pixels not k/255")
        lr_frames = px.astype(np.uint8).transpose(0, 2, 3, 1)
        lr_pad = item[f"{CAMERA}_is_pad"].numpy()
        check(bool((lr_pad == s["image_is_pad"]).all()), f"row {i}: padding masks differ")
        keep = ~lr_pad
        frames_compared += int(keep.sum())
        if not np.array_equal(lr_frames[keep], s["images"][keep]):
            d = np.abs(lr_frames[keep].astype(int) - s["images"][keep].astype(int)).max()
            problems.append(f"row {i}: unpadded frames differ (max {d})")
        if lr_pad.any():
            padded_rows += 1
            padded_frames += int(lr_pad.sum())
            first = ours.episode_frames(int(s["episode_index"]))[0]
            check(
                all(np.array_equal(f, first) for f in lr_frames[lr_pad]),
                f"row {i}: lerobot's padding is not the first frame",
            )
            check(not s["images"][lr_pad].any(), f"row {i}: our padding is not black")
    n_ep = ours.num_episodes
    print(
        f"compared {rows} rows (every row of {n_ep} episodes): {len(COLUMNS)} columns bit for "
        f"bit, {frames_compared} unpadded history frames pixel for pixel, {padded_frames} "
        f"padded frames in {padded_rows} rows (t < 3; lerobot: the first frame, ours: black)"
    )
    print(
        f"open: lerobot {open_lerobot:.2f} s, ours {open_ours:.2f} s; sequential reads: "
        f"lerobot {rows / t_lerobot:,.0f} samples/s, ours {rows / t_ours:,.0f} samples/s"
    )
    if problems:
        print(f"FAILED: {len(problems)} problems")
        for p in problems[:30]:
            print("  -", p)
        return 1
    print("OK: lerobot 0.3.3 loads the collection and serves what LeRobotReader serves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
