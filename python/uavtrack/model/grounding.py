"""The dense grounding head: which cell of the current frame holds the named target, and P_t.

The frozen EfficientNet-Lite0 sees the current 224 px frame; its stride-16 map gives a grid of
14 x 14 cells of 16 px, and its stride-8 map, folded 2 x 2 into each cell, the detail that a
target 8-16 px wide needs. The instruction (MiniLM's static token vectors, pooled by a learned
query) conditions every cell by FiLM, so that two prompts naming two actors in one frame give
two maps. The head scores every cell and a "not in view" class (the label: the cell holding
the centre of the target's projected box, ``target_box``) and regresses P_t from each cell's
own features; the estimate is the pose at the winning cell.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..benchmark.protocol import TARGET_POSE_DIM
from .configuration import POLICY_FRAME
from .text import WIDTH as TEXT_WIDTH
from .vision import STAGES, EfficientNetLite0, load_pretrained

GRID = 14
CELL_PX = POLICY_FRAME // GRID
CELLS = GRID * GRID
ABSENT = CELLS  # the class "not in view"
# The one instruction of the ablation without language: every prompt becomes this text, in
# training and in flight, so that nothing of the prompt reaches the model.
NO_LANGUAGE = "Track."
COARSE, FINE = "stride16", "stride8"
COARSE_CHANNELS, FINE_CHANNELS = STAGES[COARSE][1], STAGES[FINE][1]


def box_cells(boxes: np.ndarray) -> np.ndarray:
    """The class of each box ``[N, 4]`` (x0, y0, x1, y1 px): its centre's cell, or ABSENT.

    A box of no size (the collections' zeros) is a target not in view.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    seen = (b[:, 2] > b[:, 0]) & (b[:, 3] > b[:, 1])
    col = np.clip((b[:, 0] + b[:, 2]) / 2 // CELL_PX, 0, GRID - 1)
    row = np.clip((b[:, 1] + b[:, 3]) / 2 // CELL_PX, 0, GRID - 1)
    return np.where(seen, row * GRID + col, ABSENT).astype(np.int64)


def neighbours(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether classes `a` and `b` are cells, the same or adjacent (8-neighbourhood)."""
    a, b = np.asarray(a), np.asarray(b)
    return (
        (a >= 0)
        & (a < ABSENT)
        & (b >= 0)
        & (b < ABSENT)
        & (np.abs(a // GRID - b // GRID) <= 1)
        & (np.abs(a % GRID - b % GRID) <= 1)
    )


def box_sizes(boxes: np.ndarray) -> np.ndarray:
    """The larger side of each box in pixels (0 for a target not in view)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.maximum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]).clip(min=0.0)


class GroundingBackbone(nn.Module):
    """uint8 frames ``[T, 224, 224, 3]`` to the frozen Lite0's two maps (stride 16 and 8)."""

    def __init__(self, pretrained: bool = True) -> None:
        super().__init__()
        net = EfficientNetLite0()
        if pretrained:
            load_pretrained(net)
        net.truncate(COARSE)
        self.net = net.eval().requires_grad_(False)

    def train(self, mode: bool = True) -> GroundingBackbone:
        """Frozen: batch norm keeps its ImageNet statistics in every mode."""
        super().train(mode)
        self.net.eval()
        return self

    def forward(self, frames: Tensor) -> tuple[Tensor, Tensor]:
        """``[T, 112, 14, 14]`` and ``[T, 40, 28, 28]`` features of uint8 HWC frames."""
        net = self.net
        x = net.normalize(frames.permute(0, 3, 1, 2).to(torch.float32))
        h = F.relu6(net._bn0(net._conv_stem(x)))
        fine = h
        for i, block in enumerate(net._blocks):
            h = block(h)
            if i + 1 == STAGES[FINE][0]:
                fine = h
        return h, fine


class InstructionPool(nn.Module):
    """Token vectors ``[B, L, 384]`` to one vector ``[B, width]`` by a learned query."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.key = nn.Linear(TEXT_WIDTH, 1)
        self.out = nn.Sequential(nn.Linear(TEXT_WIDTH, width), nn.GELU(), nn.Linear(width, width))

    def forward(self, tokens: Tensor, mask: Tensor) -> Tensor:
        """Masked attention pooling of the instruction's tokens, then a GELU MLP."""
        score = self.key(tokens)[..., 0].masked_fill(mask == 0, float("-inf"))
        weight = torch.softmax(score, dim=1)[..., None]
        return self.out((weight * tokens).sum(1))


class DenseGroundingHead(nn.Module):
    """Cell scores ``[B, 197]`` (196 cells, then "not in view") and per-cell P_t ``[B, 4, 196]``.

    Args:
        width: Channels of the head's feature maps.
    """

    coords: Tensor

    def __init__(self, width: int = 128) -> None:
        super().__init__()
        ys, xs = torch.meshgrid(torch.arange(GRID), torch.arange(GRID), indexing="ij")
        coords = torch.stack([xs, ys]).to(torch.float32)[None] / (GRID - 1) - 0.5
        self.register_buffer("coords", coords, persistent=False)
        self.inp = nn.Conv2d(COARSE_CHANNELS + 4 * FINE_CHANNELS + 2, width, 1)
        self.text = InstructionPool(width)
        self.film = nn.Linear(width, 4 * width)
        self.conv1 = nn.Conv2d(width, width, 3, padding=1)
        self.conv2 = nn.Conv2d(width, width, 3, padding=1)
        self.logit = nn.Conv2d(width, 1, 1)
        self.pose = nn.Conv2d(width, TARGET_POSE_DIM, 1)
        self.absent = nn.Linear(2 * width, 1)

    def forward(
        self, coarse: Tensor, fine: Tensor, tokens: Tensor, mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Scores and poses from the two maps and the instruction's token vectors.

        Args:
            coarse: Stride-16 features ``[B, 112, 14, 14]``.
            fine: Stride-8 features ``[B, 40, 28, 28]``.
            tokens: The instruction's token vectors ``[B, L, 384]``.
            mask: Their mask ``[B, L]`` (1 = a token).
        """
        scores, poses, _ = self.maps(coarse, fine, tokens, mask)
        return scores, poses

    def maps(
        self, coarse: Tensor, fine: Tensor, tokens: Tensor, mask: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """As :meth:`forward`, with the head's last feature map ``[B, width, 14, 14]`` too.

        The map is conditioned on the instruction: the tracking model's action expert reads it.
        """
        b = coarse.shape[0]
        x = torch.cat(
            [
                coarse.to(torch.float32),
                F.pixel_unshuffle(fine.to(torch.float32), 2),
                self.coords.expand(b, -1, -1, -1),
            ],
            dim=1,
        )
        g1, b1, g2, b2 = self.film(self.text(tokens, mask))[:, :, None, None].chunk(4, dim=1)
        x = F.relu(self.inp(x) * (1 + g1) + b1)
        x = F.relu(self.conv1(x) * (1 + g2) + b2)
        x = F.relu(self.conv2(x)) + x
        pooled = torch.cat([x.mean((2, 3)), x.amax((2, 3))], dim=1)
        scores = torch.cat([self.logit(x).flatten(1), self.absent(pooled)], dim=1)
        return scores, self.pose(x).flatten(2), x


def estimate(scores: Tensor, poses: Tensor) -> tuple[Tensor, Tensor]:
    """The winning class ``[B]`` and the pose at it ``[B, 4]`` (NaN where it is ABSENT)."""
    cls = scores.argmax(dim=1)
    cell = cls.clamp(max=CELLS - 1)
    pose = poses.gather(2, cell[:, None, None].expand(-1, poses.shape[1], 1))[:, :, 0]
    nan = torch.full_like(pose, float("nan"))
    return cls, torch.where((cls == ABSENT)[:, None], nan, pose)


def grounding_loss(
    scores: Tensor, poses: Tensor, labels: Tensor, truth: Tensor, pose_weight: float = 0.2
) -> dict[str, Tensor]:
    """Cross-entropy of the cell and smooth-L1 of P_t read at the true cell (where in view).

    Args:
        scores: The head's scores ``[B, 197]``.
        poses: Its per-cell poses ``[B, 4, 196]``.
        labels: The true class ``[B]`` (:func:`box_cells`).
        truth: The true P_t ``[B, 4]`` (metres, radians).
        pose_weight: The weight of the pose term.
    """
    cell = F.cross_entropy(scores, labels)
    seen = labels < ABSENT
    if bool(seen.any()):
        at = labels[seen].clamp(max=CELLS - 1)
        pred = poses[seen].gather(2, at[:, None, None].expand(-1, poses.shape[1], 1))[:, :, 0]
        pose = F.smooth_l1_loss(pred, truth[seen])
    else:
        pose = scores.new_zeros(())
    return {"loss": cell + pose_weight * pose, "cell": cell, "pose": pose}
