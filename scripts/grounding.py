r"""Train the dense grounding head and measure it per frame (docs/GROUNDING.md).

    python scripts/grounding.py --train data/ground-a,data/ground-far \\
        --val data/ground-val-seen,data/ground-val-seen-far,data/ground-val-unseen \\
        --out runs/grounding [--epochs 8] [--width 128] [--every 2] [--no-language]

Every step resumes: the collections' backbone features are kept beside them, the head
checkpoints after each epoch. Writes ``metrics.json`` and ``metrics.md`` in ``--out``: per
validation collection, the share of in-view frames whose top cell is the target's (or a
neighbour), the pose error, by the target's size in the frame and by range.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from uavtrack.model.epochs import training_device
from uavtrack.model.grounding_training import (
    FeatureSession,
    GroundingConfig,
    GroundingRound,
    GroundingRows,
    Instructions,
    frame_metrics,
    other_type_instructions,
    predict,
    train_head,
)


def _markdown(metrics: dict[str, dict[str, Any]]) -> str:
    out = [
        "| set | slice | frames | top cell | top or neighbour | 'not in view' | median err (m) "
        "| p90 err (m) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, m in metrics.items():
        for part, v in m.items():
            if not isinstance(v, dict) or not v.get("frames"):
                continue
            out.append(
                f"| {name} | {part} | {v['frames']} | {100 * v['top']:.1f}% | "
                f"{100 * v['near']:.1f}% | {100 * v['absent']:.1f}% | "
                f"{v['pose_err_median_m']:.2f} | {v['pose_err_p90_m']:.2f} |"
            )
        out.append(
            f"| {name} | mean predictor | | | | | {m['mean_predictor_err_median_m']:.2f} | |"
        )
    return "\n".join(out) + "\n"


def main() -> None:
    """Features, training and the per-frame figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--train", required=True, help="comma list of collections and on-line rounds (.npz)"
    )
    ap.add_argument("--val", required=True, help="comma list of held-out collections")
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--every", type=int, default=2)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument(
        "--no-language",
        action="store_true",
        help="the ablation: every instruction replaced by one text (NO_LANGUAGE)",
    )
    ap.add_argument(
        "--device", default="auto", help="auto (the GPU when there is one), cpu or cuda"
    )
    a = ap.parse_args()
    try:
        device = training_device(a.device)
    except ValueError as e:
        ap.error(str(e))  # exit 2: bad input
    torch.set_num_threads(2)
    progress = not a.no_progress
    cfg = GroundingConfig(
        train=tuple(a.train.split(",")),
        every=a.every,
        width=a.width,
        epochs=a.epochs,
        language=not a.no_language,
    )
    instructions = Instructions(language=cfg.language)
    session = FeatureSession()
    train = [
        GroundingRound(p, instructions)
        if p.endswith(".npz")
        else GroundingRows(p, a.every, instructions, session, progress)
        for p in cfg.train
    ]
    val = [GroundingRows(p, a.every, instructions, session, progress) for p in a.val.split(",")]
    head = train_head(cfg, a.out, instructions, train, progress, device=device)
    seen = np.concatenate([r.labels for r in train]) < 196
    mean_pose = np.concatenate([r.poses for r in train])[seen].mean(0)
    metrics = {}
    for rows in val:
        classes, poses = predict(head, instructions, rows)
        m = frame_metrics(rows.labels, classes, rows.poses, poses, rows.sizes, mean_pose)
        metrics[rows.path.name] = m
        if not cfg.language:
            continue
        # The language check: the same frames, each with an instruction naming the other type.
        own = rows.text_ids
        rows.text_ids = instructions.ids(other_type_instructions(list(rows.texts)))
        other, other_poses = predict(head, instructions, rows)
        rows.text_ids = own
        m["other type's instruction"] = frame_metrics(
            rows.labels, other, rows.poses, other_poses, rows.sizes
        )["all"] | {"top_cell_moved": float((other != classes).mean())}
    out = Path(a.out)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    (out / "metrics.md").write_text(_markdown(metrics))
    print(_markdown(metrics))


if __name__ == "__main__":
    main()
