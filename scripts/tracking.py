"""Train the tracking model's action expert on a grounding head, and export it (contract v1).

    python scripts/tracking.py --head runs/grounding-v4 --train data/ground-a,data/ground-far
        [--rounds runs/tracking-v1/round-3000.npz --init runs/tracking-v1]
        --out runs/tracking-v1 [--epochs 10] [--model read_grounding=false]

The head's outputs on every grounding row of each collection (the cached features of
``scripts/grounding.py``) are kept in ``DATASET/tracking-rows-HEAD.npz``; the epochs
checkpoint in ``OUT/latest.pt`` and a killed run resumes where it stopped. ``--init`` starts
from another run's weights (an on-line round: its rows added with ``--rounds``). The model
is then exported to ``OUT/model.onnx`` and checked against torch; fly it with
``uavtrack evaluate OUT/model.onnx``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from uavtrack.model.epochs import config_dict, training_device
from uavtrack.model.export import write_contract
from uavtrack.model.grounding_training import FeatureSession, GroundingRows, Instructions
from uavtrack.model.tracking import TEXT_TOKENS, TrackingConfig, TrackingVLA
from uavtrack.model.tracking_training import (
    ARRAYS,
    TrackingTrainConfig,
    concat,
    load_head,
    load_round,
    tracking_rows,
    train_tracking,
)


def rows_of(path: str, head: str, model: TrackingVLA, instructions: Instructions) -> dict:
    """A collection's arrays, computed once into ``DATASET/tracking-rows-HEAD.npz``."""
    cache = Path(path) / f"tracking-rows-{Path(head).name}.npz"
    if cache.is_file():
        with np.load(cache) as z:
            return {k: z[k] for k in ARRAYS}
    rows = GroundingRows(path, 2, instructions, FeatureSession())
    d = tracking_rows(model, rows, instructions)
    part = cache.with_suffix(".part.npz")
    np.savez(part, **d)
    part.replace(cache)
    return d


def model_config(settings: list[str]) -> TrackingConfig:
    """The architecture with ``--model key=value`` settings (the ablations) applied.

    Raises:
        ValueError: A setting names no field or gives a value of the wrong kind.
    """
    fields = {f.name: f for f in dataclasses.fields(TrackingConfig)}
    changes: dict[str, object] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--model {item!r}: expected KEY=VALUE, KEY one of {sorted(fields)}")
        kind = type(getattr(TrackingConfig(), key))
        if kind is bool:
            if value.lower() not in ("true", "false"):
                raise ValueError(f"--model {key}={value!r}: expected true or false")
            changes[key] = value.lower() == "true"
        else:
            try:
                changes[key] = kind(value)
            except ValueError:
                raise ValueError(f"--model {key}={value!r}: expected a {kind.__name__}") from None
    return dataclasses.replace(TrackingConfig(), **changes)  # type: ignore[arg-type]


def main() -> None:
    """Trains (resuming), then exports and checks ``OUT/model.onnx``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--head", required=True, help="a grounding run folder")
    ap.add_argument("--train", required=True, help="collections, comma-separated")
    ap.add_argument("--rounds", default="", help="recorded rounds (.npz), comma-separated")
    ap.add_argument("--out", required=True)
    ap.add_argument("--init", default="", help="a tracking run to start from (a DAgger round)")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--name", help="the export's name (default: the folder's)")
    ap.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an architecture setting (TrackingConfig), e.g. read_grounding=false; repeatable",
    )
    ap.add_argument(
        "--device", default="auto", help="auto (the GPU when there is one), cpu or cuda"
    )
    a = ap.parse_args()
    try:
        device = training_device(a.device)
    except ValueError as e:
        ap.error(str(e))  # exit 2: bad input
    try:
        arch = model_config(a.model)
    except ValueError as e:
        ap.error(str(e))  # exit 2: bad input
    torch.set_num_threads(2)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    train = tuple(p for p in a.train.split(",") if p)
    rounds = tuple(p for p in a.rounds.split(",") if p)
    cfg = TrackingTrainConfig(
        head=a.head,
        train=train,
        rounds=rounds,
        init=a.init,
        model=arch,
        epochs=a.epochs,
        seed=a.seed,
    )
    probe = TrackingVLA(cfg.model)
    load_head(probe, a.head)
    instructions = Instructions(language=arch.read_language)
    parts = [rows_of(p, a.head, probe, instructions) for p in train]
    parts += [load_round(r) for r in rounds]
    data = concat(parts)
    print(f"{len(data['labels'])} rows from {len(train)} collections and {len(rounds)} rounds")
    model = train_tracking(cfg, out, data, device=device)
    meta = {"uavtrack.tracking": json.dumps(config_dict(cfg))}
    result = write_contract(
        model,
        out / "model.onnx",
        ["actions", "target_pose"],
        a.name or out.name,
        TEXT_TOKENS,
        meta,
    )
    assert result is not None
    size = (out / "model.onnx").stat().st_size / 2**20
    print(f"wrote {out / 'model.onnx'} ({size:.1f} MiB); {result.text()}")


if __name__ == "__main__":
    main()
