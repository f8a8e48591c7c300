"""The reference model as a :class:`uavtrack.Policy`, evaluated in torch without exporting.

``uavtrack.evaluate(TorchPolicy.from_checkpoint("runs/vla"), "seen", quick=True)`` scores a
checkpoint directly (the same inputs as the export: frames, state, MiniLM tokens, the
harness's noise), for a quick look during training, DAgger roll-outs later, and as the torch
eager side of the latency comparison.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..benchmark.policy import PolicyBatch, PolicyInputs
from .modeling import UavTrackVLA


class TorchPolicy:
    """A :class:`UavTrackVLA` behind the ``uavtrack.Policy`` protocol.

    Args:
        model: The model (put in eval mode).
        name: Shown in the result tables.
        source: Recorded in ``run.json``.
    """

    inputs = PolicyInputs(images=True, noise=True)

    def __init__(self, model: UavTrackVLA, name: str, source: str = "") -> None:
        from .training import Tokens

        self.model = model.eval()
        self.name = name
        self.source = source or f"torch:{name}"
        self.tokens = Tokens(model.cfg.max_tokens)

    @classmethod
    def from_checkpoint(cls, path: str | Path, ema: bool = True) -> TorchPolicy:
        """The policy of a checkpoint file or training folder (EMA weights by default)."""
        from .checkpoint import load_checkpoint

        ckpt = load_checkpoint(path)
        weights = "ema" if ema else "raw"
        return cls(ckpt.model(ema=ema), ckpt.config.name, f"torch:{ckpt.path}:{weights}")

    @torch.inference_mode()
    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, np.ndarray | None]:
        """Actions ``[B, 25, 4]`` and, with the grounding head, target poses ``[B, 4]``."""
        if batch.images is None or batch.noise is None:
            raise ValueError("TorchPolicy needs images and noise in its batch")
        ids, mask = self.tokens(list(batch.instructions))
        actions, pose = self.model(
            torch.from_numpy(batch.images),
            torch.from_numpy(np.asarray(batch.state, dtype=np.float32)),
            ids,
            mask,
            torch.from_numpy(batch.noise),
        )
        return actions.numpy(), None if self.model.head is None else pose.numpy()
