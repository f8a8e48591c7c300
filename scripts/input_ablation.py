"""Which inputs a trained checkpoint reads: held-out errors with one input taken away.

Behaviour cloning from histories can learn to copy the UAV's own state instead of reading
the frames (the "copycat" failure); held-out loss does not show it, since the state
predicts the next chunk well on the expert's own trajectories. This script scores a
checkpoint on its config's held-out rows (the same rows training validates on) with every
input, then with the state replaced by the batch mean, the frames by black frames, only the
history frames blacked out, and each row given another row's frames. It prints the grounding
head's L_pos and the flow loss, and the error of the action chunks sampled in 10 Euler steps,
from the noise and from zero noise (normalised units: a per-tick mean chunk scores about 1).

Needs ``[train]`` and a config with ``train.cache_features`` (the features are read from
``train.feature_dir``, or computed there first):

    python scripts/input_ablation.py CHECKPOINT configs/vla-224.toml [--rows 512]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
import torch

from uavtrack.model.checkpoint import load_checkpoint
from uavtrack.model.configuration import load_config
from uavtrack.model.datasets import ConcatDataset, open_datasets, split
from uavtrack.model.features import CachedFeatures
from uavtrack.model.modeling import sample_time
from uavtrack.model.training import Tokens, to_tensors

Batch = dict[str, torch.Tensor]
MICRO = 64


def _ablations(black: torch.Tensor) -> dict[str, Callable[[Batch], None]]:
    def mean_state(b: Batch) -> None:
        b["state"] = b["state"] * 0 + b["state"].mean(0)

    def black_frames(b: Batch) -> None:
        b["features"] = black.to(b["features"].dtype).expand_as(b["features"]).clone()

    def black_history(b: Batch) -> None:
        b["features"][:, :-1] = black.to(b["features"].dtype)

    def other_rows(b: Batch) -> None:
        order = torch.randperm(len(b["features"]), generator=torch.Generator().manual_seed(0))
        b["features"] = b["features"][order]

    return {
        "every input": lambda b: None,
        "state -> batch mean": mean_state,
        "frames -> black": black_frames,
        "history -> black": black_history,
        "frames of other rows": other_rows,
    }


def main() -> int:
    """Prints the table of held-out errors, one row per ablation."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("config", help="the run's config (for its datasets and feature folder)")
    p.add_argument("--rows", type=int, default=512, help="held-out rows scored")
    args = p.parse_args()
    torch.set_num_threads(1)
    config = load_config(args.config)
    if not config.train.cache_features:
        p.error(f"{args.config}: expected train.cache_features = true")
    model = load_checkpoint(args.checkpoint).model()
    whole = open_datasets(config.dataset_paths())
    parts = whole.parts if isinstance(whole, ConcatDataset) else [whole]
    cached = [CachedFeatures(d, model.vision, config.feature_path(), False) for d in parts]
    _, val = split(ConcatDataset(cached), config.train.val_fraction)
    assert val is not None, "the config holds no rows out (train.val_fraction)"
    n = min(args.rows, len(val))
    rows = np.linspace(0, len(val) - 1, n).round().astype(np.int64)
    tokens = Tokens(config.model.max_tokens)
    g = torch.Generator().manual_seed(123)
    noise, times = torch.randn(n, 25, 4, generator=g), sample_time(n, g)
    black = torch.from_numpy(cached[0].black.astype(np.float32))
    print("| inputs | L_pos | L_flow | chunk MSE, noise | chunk MSE, zero noise |")
    print("|---|---:|---:|---:|---:|")
    for name, ablate in _ablations(black).items():
        sums = np.zeros(4)
        for start in range(0, n, MICRO):
            part = slice(start, min(n, start + MICRO))
            b = to_tensors(val.batch(rows[part]), tokens, config.train.label, None)
            ablate(b)
            with torch.no_grad():
                losses = model.losses(b, noise[part], times[part], 2.0, 0.1)
                hidden, bias = model.encode(
                    model.vision.tokens(b["features"]), b["state"], b["ids"], b["mask"]
                )
                want = model.normalizer.normalize("actions", b["actions"])
                errs = [
                    float(((model.sample(hidden, bias, z) - want) ** 2).mean())
                    for z in (noise[part], torch.zeros_like(noise[part]))
                ]
            w = (part.stop - part.start) / n
            sums += w * np.array([float(losses["pos"]), float(losses["flow"]), *errs])
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in sums) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
