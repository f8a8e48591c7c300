"""Image augmentation as openpi does it: small crops, small rotations, colour jitter.

One random transform per sample, the same for its four frames (the history must stay
consistent), drawn from a ``torch.Generator`` so that a resumed training draws the same.
Black padding frames stay black (the jitter only scales).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

CROP = 0.05  # up to 5% of each side cut away (then scaled back)
ROTATE_DEG = 5.0
BRIGHTNESS, CONTRAST, SATURATION = 0.3, 0.4, 0.5


def _uniform(n: int, lo: float, hi: float, g: torch.Generator) -> Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=g)


def augment(images: Tensor, generator: torch.Generator) -> Tensor:
    """Augmented frames: uint8 ``[B, 4, H, W, 3]`` in, uint8 of the same shape out."""
    b, f, h, w, c = images.shape
    x = images.permute(0, 1, 4, 2, 3).reshape(b, f * c, h, w).to(torch.float32) / 255.0
    scale = 1.0 - _uniform(b, 0.0, CROP, generator)
    shift = _uniform(2 * b, -1.0, 1.0, generator).view(b, 2) * (1.0 - scale)[:, None]
    angle = _uniform(b, -ROTATE_DEG, ROTATE_DEG, generator) * math.pi / 180
    cos, sin = torch.cos(angle) * scale, torch.sin(angle) * scale
    theta = torch.stack(
        [torch.stack([cos, -sin, shift[:, 0]], 1), torch.stack([sin, cos, shift[:, 1]], 1)], 1
    )
    grid = F.affine_grid(theta, [b, f * c, h, w], align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    x = x.view(b, f, c, h, w)
    bright = _uniform(b, 1 - BRIGHTNESS, 1 + BRIGHTNESS, generator).view(b, 1, 1, 1, 1)
    contrast = _uniform(b, 1 - CONTRAST, 1 + CONTRAST, generator).view(b, 1, 1, 1, 1)
    sat = _uniform(b, 1 - SATURATION, 1 + SATURATION, generator).view(b, 1, 1, 1, 1)
    x = x * bright
    mean = x.mean(dim=(2, 3, 4), keepdim=True)
    x = (x - mean) * contrast + mean
    gray = x.mean(dim=2, keepdim=True)
    x = (x - gray) * sat + gray
    black = (images.reshape(b, f, -1).amax(-1) == 0).view(b, f, 1, 1, 1)
    x = torch.where(black, torch.zeros_like(x), x)
    out = (x.clamp(0, 1) * 255).round().to(torch.uint8)
    return out.permute(0, 1, 3, 4, 2).contiguous()
