"""Training checkpoints as one safetensors file each: weights, EMA weights, optimiser state.

Tensor keys: ``model/<name>`` (the raw weights and buffers), ``ema/<name>`` (the exponential
moving average that is exported), ``optim/<index>/<field>`` (AdamW's moments and step per
parameter, in the optimiser's order). The safetensors metadata holds the format, the step,
the config and the dataset fingerprint as JSON text, so a checkpoint alone rebuilds the
model (:meth:`Checkpoint.model`) and resumes its training.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from ..errors import InvalidParameterError
from .configuration import Config, config_from_dict
from .modeling import UavTrackVLA

FORMAT = "uavtrack-checkpoint-1"
LATEST = "latest.safetensors"


@dataclass
class Checkpoint:
    """A loaded checkpoint.

    Attributes:
        config: The training config.
        step: Optimiser steps done.
        dataset: The dataset fingerprint it was trained on.
        tensors: Every stored tensor by key.
        path: Where it was read from.
    """

    config: Config
    step: int
    dataset: dict[str, Any]
    tensors: dict[str, Tensor]
    path: Path

    def state(self, prefix: str) -> dict[str, Tensor]:
        """The tensors under ``prefix/`` with the prefix removed."""
        cut = len(prefix) + 1
        return {k[cut:]: v for k, v in self.tensors.items() if k.startswith(prefix + "/")}

    def model(self, ema: bool = True) -> UavTrackVLA:
        """The model with the EMA (default) or the raw weights, in eval mode.

        The pretrained packages are not read: every weight comes from the checkpoint.
        """
        cfg = replace(self.config.model, pretrained_vision=False, pretrained_text=False)
        model = UavTrackVLA(cfg)
        model.load_state_dict(self.state("ema" if ema else "model"), strict=True)
        return model.eval()


def _contiguous(state: dict[str, Tensor], prefix: str) -> dict[str, Tensor]:
    return {f"{prefix}/{k}": v.detach().cpu().contiguous().clone() for k, v in state.items()}


def save_checkpoint(
    path: str | Path,
    config: Config,
    step: int,
    model: torch.nn.Module,
    ema: dict[str, Tensor],
    optimizer: torch.optim.Optimizer,
    dataset: dict[str, Any],
) -> Path:
    """Writes a checkpoint atomically (a temporary file renamed into place).

    Args:
        path: The ``.safetensors`` file.
        config: The training config.
        step: Optimiser steps done.
        model: The model being trained.
        ema: The EMA weights (same keys as the model's state dict).
        optimizer: The AdamW optimiser (one parameter group order, as built by the trainer).
        dataset: The dataset fingerprint.
    """
    from safetensors.torch import save_file

    tensors = _contiguous(model.state_dict(), "model") | _contiguous(ema, "ema")
    for index, state in optimizer.state_dict()["state"].items():
        for field, value in state.items():
            t = value if isinstance(value, Tensor) else torch.tensor(value)
            tensors[f"optim/{index}/{field}"] = t.detach().cpu().contiguous().clone()
    meta = {
        "format": FORMAT,
        "step": str(step),
        "config": json.dumps(config.to_dict()),
        "dataset": json.dumps(dataset),
    }
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(".tmp")
    save_file(tensors, str(tmp), metadata=meta)
    os.replace(tmp, target)
    return target


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Reads a checkpoint file, or the latest checkpoint of a training folder.

    Raises:
        InvalidParameterError: no such file, or not a uavtrack checkpoint.
    """
    from safetensors import safe_open
    from safetensors.torch import load_file

    p = Path(path)
    if p.is_dir():
        p = p / "checkpoints" / LATEST if (p / "checkpoints").is_dir() else p / LATEST
    if not p.is_file():
        raise InvalidParameterError(f"checkpoint {str(p)!r} does not exist")
    try:
        with safe_open(str(p), "pt") as f:
            meta = f.metadata() or {}
    except Exception as e:  # safetensors raises its own error types on a bad header
        raise InvalidParameterError(f"{p} is not a safetensors file: {e}") from e
    if meta.get("format") != FORMAT:
        raise InvalidParameterError(
            f"{p} is not a uavtrack checkpoint (format {meta.get('format')!r}, expected {FORMAT!r})"
        )
    config = config_from_dict(json.loads(meta["config"]))
    return Checkpoint(
        config=config,
        step=int(meta["step"]),
        dataset=json.loads(meta["dataset"]),
        tensors=load_file(str(p)),
        path=p,
    )


def optimizer_state(ckpt: Checkpoint, optimizer: torch.optim.Optimizer) -> dict[str, Any]:
    """`optimizer`'s state dict with the checkpoint's per-parameter state put in."""
    state = optimizer.state_dict()
    per_param: dict[int, dict[str, Tensor]] = {}
    for key, value in ckpt.state("optim").items():
        index, field = key.split("/", 1)
        per_param.setdefault(int(index), {})[field] = value
    state["state"] = per_param
    return state
