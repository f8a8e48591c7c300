"""Small transformer pieces of the reference model: attention, blocks, time embedding.

Written with plain ``Linear`` layers and ``scaled_dot_product_attention`` so that they export
to ONNX as they are (no fused fast paths), and typed for mypy.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def key_bias(mask: Tensor, dtype: torch.dtype) -> Tensor:
    """An additive attention bias ``[B, 1, 1, T]`` from a key mask ``[B, T]`` (1 = attend)."""
    return (1.0 - mask[:, None, None, :].to(dtype)) * torch.finfo(dtype).min


class Attention(nn.Module):
    """Multi-head attention of queries ``[B, N, D]`` over keys and values ``[B, T, D]``."""

    def __init__(self, width: int, heads: int, kv_width: int | None = None) -> None:
        super().__init__()
        kv = kv_width or width
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.k = nn.Linear(kv, width)
        self.v = nn.Linear(kv, width)
        self.out = nn.Linear(width, width)

    def project_kv(self, context: Tensor) -> tuple[Tensor, Tensor]:
        """Keys and values ``[B, heads, T, D / heads]`` of `context` (cacheable)."""
        b, t, _ = context.shape
        h = self.heads
        d = self.q.out_features
        k = self.k(context).view(b, t, h, d // h).transpose(1, 2)
        v = self.v(context).view(b, t, h, d // h).transpose(1, 2)
        return k, v

    def attend(self, x: Tensor, k: Tensor, v: Tensor, bias: Tensor | None = None) -> Tensor:
        """Attends `x` to projected keys and values; `bias` is added to the scores."""
        b, n, d = x.shape
        q = self.q(x).view(b, n, self.heads, d // self.heads).transpose(1, 2)
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)
        return self.out(o.transpose(1, 2).reshape(b, n, d))

    def forward(self, x: Tensor, context: Tensor, bias: Tensor | None = None) -> Tensor:
        """Attends `x` to `context`; `bias` is added to the scores (``[B, 1, 1, T]``)."""
        k, v = self.project_kv(context)
        return self.attend(x, k, v, bias)


class Mlp(nn.Module):
    """Linear, GELU, linear."""

    def __init__(self, width: int, hidden: int, out: int | None = None) -> None:
        super().__init__()
        self.fc1 = nn.Linear(width, hidden)
        self.fc2 = nn.Linear(hidden, out or width)

    def forward(self, x: Tensor) -> Tensor:
        """The MLP of `x`."""
        return self.fc2(F.gelu(self.fc1(x)))


class Block(nn.Module):
    """A pre-LayerNorm transformer block: self-attention, optional cross-attention, MLP."""

    def __init__(
        self,
        width: int,
        heads: int,
        mlp_ratio: int,
        dropout: float = 0.0,
        cross_width: int | None = None,
    ) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(width)
        self.attn = Attention(width, heads)
        self.cross: Attention | None = None
        if cross_width is not None:
            self.norm_cross = nn.LayerNorm(width)
            self.cross = Attention(width, heads, cross_width)
        self.norm2 = nn.LayerNorm(width)
        self.mlp = Mlp(width, width * mlp_ratio)
        self.drop = nn.Dropout(dropout)

    def forward(
        self,
        x: Tensor,
        bias: Tensor | None = None,
        cross_kv: tuple[Tensor, Tensor] | None = None,
        context_bias: Tensor | None = None,
    ) -> Tensor:
        """One block.

        `cross_kv` (:meth:`Attention.project_kv` of the context) feeds the cross-attention,
        masked by `context_bias`.
        """
        h = self.norm1(x)
        x = x + self.drop(self.attn(h, h, bias))
        if self.cross is not None and cross_kv is not None:
            k, v = cross_kv
            x = x + self.drop(self.cross.attend(self.norm_cross(x), k, v, context_bias))
        return x + self.drop(self.mlp(self.norm2(x)))


def keep_unread_inputs(state: Tensor, ids: Tensor, mask: Tensor) -> Tensor:
    """`state` unchanged, but reading the instruction's `ids` and `mask`.

    A model without language does not use the contract's instruction inputs, and an ONNX
    export drops the inputs nothing reads; this keeps them in the graph.
    """
    return state + 0.0 * (ids[:, :1] + mask[:, :1]).to(state.dtype)


def sincos_time(t: Tensor, dim: int, min_period: float = 4e-3, max_period: float = 4.0) -> Tensor:
    """The sinusoidal (openpi's) embedding of flow times ``t`` ``[B]`` -> ``[B, dim]``.

    Periods are spaced geometrically from `min_period` to `max_period` (pi0's choice for
    times in [0, 1]).
    """
    if dim % 2:
        raise ValueError(f"time embedding width {dim} is odd")
    fraction = torch.linspace(0.0, 1.0, dim // 2, device=t.device, dtype=torch.float32)
    period = min_period * (max_period / min_period) ** fraction
    angle = t.to(torch.float32)[:, None] * (2 * math.pi / period)[None, :]
    return torch.cat([torch.sin(angle), torch.cos(angle)], dim=-1)


def sincos_grid(side: int, dim: int) -> Tensor:
    """A fixed 2-D sinusoidal position code of a ``side x side`` token grid ``[side^2, dim]``.

    Rows follow the grid in row-major order (as ``flatten`` of a ``[C, H, W]`` map); a
    quarter of the channels each are sin and cos of the column and of the row, with periods
    spaced geometrically from 3 to ``4 * side`` tokens so that every channel tells the
    positions of a small grid apart.
    """
    if dim % 4:
        raise ValueError(f"grid position width {dim} is not a multiple of 4")
    fraction = torch.linspace(0.0, 1.0, dim // 4, dtype=torch.float32)
    period = 3.0 * (4.0 * side / 3.0) ** fraction
    index = torch.arange(side, dtype=torch.float32)
    angle = index[:, None] * (2 * math.pi / period)[None, :]  # [side, dim / 4]
    one_axis = torch.cat([torch.sin(angle), torch.cos(angle)], dim=-1)  # [side, dim / 2]
    rows = one_axis[:, None, :].expand(side, side, dim // 2)
    columns = one_axis[None, :, :].expand(side, side, dim // 2)
    return torch.cat([columns, rows], dim=-1).reshape(side * side, dim)
