"""Normalisation statistics of state, actions and target pose, stored in the model.

:class:`Normalizer` holds mean and standard deviation as buffers, so that they travel with
every checkpoint and export (the ONNX graph maps physical units in and out itself).
:func:`compute_stats` reads them off samples of a dataset.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import Tensor, nn

from ..benchmark.protocol import ACTION_DIM, CHUNK_LEN, STATE_DIM, TARGET_POSE_DIM

STD_FLOOR = 1e-3  # a feature that never changes (vz in a flat town) is not divided by ~0
SHAPES: dict[str, tuple[int, ...]] = {
    "state": (STATE_DIM,),
    "actions": (CHUNK_LEN, ACTION_DIM),
    "target_pose": (TARGET_POSE_DIM,),
}


class Normalizer(nn.Module):
    """Per-feature ``(x - mean) / std`` of state ``[4]``, actions ``[25, 4]``, pose ``[4]``.

    The action statistics are per tick and axis: the displacement to tick 25 is about 25
    times the one to tick 1. Identity until :meth:`set_stats`.
    """

    state_mean: Tensor
    state_std: Tensor
    actions_mean: Tensor
    actions_std: Tensor
    target_pose_mean: Tensor
    target_pose_std: Tensor

    def __init__(self) -> None:
        super().__init__()
        for key, shape in SHAPES.items():
            self.register_buffer(f"{key}_mean", torch.zeros(shape))
            self.register_buffer(f"{key}_std", torch.ones(shape))

    @torch.no_grad()
    def set_stats(self, stats: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> None:
        """Sets ``{key: (mean, std)}`` for some of state, actions, target_pose.

        Raises:
            ValueError: an unknown key or a shape other than the feature's.
        """
        for key, (mean, std) in stats.items():
            if key not in SHAPES:
                raise ValueError(f"unknown statistics {key!r}; expected some of {list(SHAPES)}")
            m = torch.as_tensor(np.asarray(mean, dtype=np.float32))
            s = torch.as_tensor(np.asarray(std, dtype=np.float32)).clamp_min(STD_FLOOR)
            if tuple(m.shape) != SHAPES[key] or tuple(s.shape) != SHAPES[key]:
                raise ValueError(
                    f"statistics {key!r} of shape {list(m.shape)}; expected {list(SHAPES[key])}"
                )
            getattr(self, f"{key}_mean").copy_(m)
            getattr(self, f"{key}_std").copy_(s)

    def normalize(self, key: str, x: Tensor) -> Tensor:
        """`x` in units of the statistics of `key`."""
        return (x - getattr(self, f"{key}_mean")) / getattr(self, f"{key}_std")

    def denormalize(self, key: str, x: Tensor) -> Tensor:
        """`x` back in physical units."""
        return x * getattr(self, f"{key}_std") + getattr(self, f"{key}_mean")


def compute_stats(samples: Mapping[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Mean and standard deviation of each feature over the first axis of stacked samples.

    Args:
        samples: ``state`` [N, 4], ``actions`` [N, 25, 4] and, where present,
            ``target_pose`` [N, 4].
    """
    out = {}
    for key in SHAPES:
        if key in samples:
            x = np.asarray(samples[key], dtype=np.float64)
            out[key] = (x.mean(0).astype(np.float32), x.std(0).astype(np.float32))
    return out
