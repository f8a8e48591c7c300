"""The reference UAV-Track VLA in torch: encoders, temporal compression, fusion, two heads.

Inputs are exactly the harness's (contract v1): ``images`` uint8 ``[B, 4, 224, 224, 3]``
(letterboxed, frames t-3 .. t), ``state`` ``[B, 4]``, ``instruction_ids`` / ``_mask``
``[B, L]`` and ``noise`` ``[B, 25, 4]``. In order:

1. :class:`VisualEncoder`: EfficientNet-Lite0 up to a stage gives N tokens per frame; the
   current frame keeps N, each history frame goes through one bias-free linear map over the
   token axis, N -> ceil(N / 4) (the temporal compression net); a learnable positional
   embedding over all visual tokens, initialised to zeros, is added.
2. The instruction through MiniLM (or its static table), projected to the width D; S_t as
   one token.
3. A pre-LN transformer over [visual, instruction, state] tokens (the fusion).
4. :class:`GroundingHead`: one learnable query ~ N(0, 0.02) pools the fused tokens by
   cross-attention, a 2-layer GELU MLP predicts P_t (Xavier-uniform weights, zero biases).
5. :class:`ActionExpert`: flow matching as pi0: velocity of ``x_t = t * noise + (1 - t) *
   actions`` given a sinusoidal time embedding, attending to the fused tokens; 10 Euler steps
   from ``noise`` (t = 1) to the actions (t = 0) at inference.

State, actions and pose are normalised by :class:`~.normalization.Normalizer` inside.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..benchmark.protocol import ACTION_DIM, CHUNK_LEN, HISTORY_FRAMES, STATE_DIM, TARGET_POSE_DIM
from .configuration import POLICY_FRAME, ModelConfig
from .layers import Attention, Block, Mlp, key_bias, sincos_grid, sincos_time
from .normalization import Normalizer
from .text import WIDTH as TEXT_WIDTH
from .text import StaticText, build_text_encoder
from .vision import STAGES, EfficientNetLite0, load_pretrained, output_side

TIME_MIN = 1e-3  # flow times are drawn in (0.001, 1), as openpi


def resize_frames(x: Tensor, size: int) -> Tensor:
    """Float frames ``[N, 3, 224, 224]`` to `size`: box averaging for a divisor, else bilinear."""
    if size == POLICY_FRAME:
        return x
    if POLICY_FRAME % size == 0:
        return F.avg_pool2d(x, POLICY_FRAME // size)
    return F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)


class VisualEncoder(nn.Module):
    """Four frames to visual tokens ``[B, T_v, D]``: 3 compressed history frames, then t."""

    frame_position: Tensor | None

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        backbone = EfficientNetLite0()
        if cfg.pretrained_vision:
            load_pretrained(backbone)
        backbone.truncate(cfg.vision_stage)
        self.backbone = backbone
        _, channels, stride = STAGES[cfg.vision_stage]
        side = output_side(cfg.image_size, stride)
        self.tokens_per_frame = side * side
        n = self.tokens_per_frame
        self.history_tokens = (
            math.ceil(n / cfg.compression_ratio) if cfg.temporal_compression else n
        )
        self.compress: nn.Linear | None = None
        if cfg.temporal_compression:
            self.compress = nn.Linear(n, self.history_tokens, bias=False)
        self.num_tokens = n + (HISTORY_FRAMES - 1) * self.history_tokens
        self.proj = nn.Linear(channels, cfg.hidden)
        # A constant, not a weight: left out of the checkpoints (which load either way).
        code = sincos_grid(side, cfg.hidden) if cfg.frame_positions else None
        self.register_buffer("frame_position", code, persistent=False)
        self.pos_embedding = nn.Parameter(torch.zeros(1, self.num_tokens, cfg.hidden))
        if cfg.freeze_vision:
            self.backbone.requires_grad_(False)
        self.backbone.eval()  # from the start: features computed before any .train() call too

    def train(self, mode: bool = True) -> VisualEncoder:
        """As ``nn.Module.train``, but the backbone's batch norm keeps its ImageNet statistics."""
        super().train(mode)
        self.backbone.eval()
        return self

    def per_frame(self, frames: Tensor) -> Tensor:
        """uint8 frames ``[T, 224, 224, 3]`` to the backbone's features ``[T, N, C]``."""
        x = resize_frames(frames.permute(0, 3, 1, 2).to(torch.float32), self.cfg.image_size)
        f = self.backbone.features(self.backbone.normalize(x), self.cfg.vision_stage)
        return f.flatten(2).transpose(1, 2)

    def frame_features(self, images: Tensor) -> Tensor:
        """uint8 ``[B, 4, 224, 224, 3]`` to the backbone's features ``[B, 4, N, C]``.

        With a frozen backbone these are fixed, so training can compute them once per frame
        (``train.cache_features``, :mod:`.features`) and start from :meth:`tokens`.
        """
        b = images.shape[0]
        f = self.per_frame(images.reshape(b * HISTORY_FRAMES, POLICY_FRAME, POLICY_FRAME, 3))
        return f.reshape(b, HISTORY_FRAMES, self.tokens_per_frame, -1)

    def tokens(self, features: Tensor) -> Tensor:
        """Backbone features ``[B, 4, N, C]`` to tokens ``[B, T_v, D]`` (history first)."""
        f = self.proj(features.to(self.proj.weight.dtype))  # [B, 4, N, D]
        if self.frame_position is not None:
            f = f + self.frame_position
        history = f[:, : HISTORY_FRAMES - 1]
        if self.compress is not None:
            history = self.compress(history.transpose(2, 3)).transpose(2, 3)
        tokens = torch.cat([history.flatten(1, 2), f[:, HISTORY_FRAMES - 1]], dim=1)
        return tokens + self.pos_embedding

    def forward(self, images: Tensor) -> Tensor:
        """uint8 ``[B, 4, 224, 224, 3]`` to tokens ``[B, T_v, D]`` (history first, oldest first)."""
        return self.tokens(self.frame_features(images))


class GroundingHead(nn.Module):
    """Cross-attention pooling with one learnable query, then a 2-layer GELU MLP -> P_t."""

    def __init__(self, width: int, heads: int) -> None:
        super().__init__()
        self.query = nn.Parameter(torch.empty(1, 1, width))
        self.attn = Attention(width, heads)
        self.mlp = Mlp(width, width, TARGET_POSE_DIM)
        nn.init.normal_(self.query, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, hidden: Tensor, bias: Tensor) -> Tensor:
        """The normalised pose ``[B, 4]`` from fused tokens ``[B, T, D]``."""
        q = self.query.expand(hidden.shape[0], -1, -1)
        return self.mlp(self.attn(q, hidden, bias)[:, 0])


class ActionExpert(nn.Module):
    """The flow-matching velocity field over the 25 action tokens, attending to the context."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        w = cfg.action_hidden
        self.width = w
        self.action_in = nn.Linear(ACTION_DIM, w)
        self.time_in = nn.Linear(2 * w, w)
        self.time_out = nn.Linear(w, w)
        self.position = nn.Parameter(torch.empty(1, CHUNK_LEN, w))
        nn.init.normal_(self.position, std=0.02)
        self.context = nn.Linear(cfg.hidden, w)
        self.pose_in = nn.Linear(TARGET_POSE_DIM, w) if cfg.pose_to_expert else None
        self.blocks = nn.ModuleList(
            Block(w, cfg.heads, cfg.mlp_ratio, cfg.dropout, cross_width=w)
            for _ in range(cfg.action_layers)
        )
        self.norm = nn.LayerNorm(w)
        self.out = nn.Linear(w, ACTION_DIM)

    def prepare(self, hidden: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Each block's cross-attention keys and values, computed once for all Euler steps."""
        ctx = self.context(hidden)
        out = []
        for block in self.blocks:
            assert isinstance(block, Block) and block.cross is not None
            out.append(block.cross.project_kv(ctx))
        return out

    def forward(
        self,
        x_t: Tensor,
        t: Tensor,
        kv: list[tuple[Tensor, Tensor]],
        bias: Tensor,
        pose: Tensor | None = None,
    ) -> Tensor:
        """The velocity ``[B, 25, 4]`` at noisy actions `x_t` and times `t` ``[B]``.

        `pose` is the grounding head's normalised estimate ``[B, 4]``, read with
        ``model.pose_to_expert`` (and ignored without it).
        """
        a = self.action_in(x_t)
        te = sincos_time(t, self.width)[:, None, :].expand(-1, CHUNK_LEN, -1)
        h = self.time_out(F.silu(self.time_in(torch.cat([a, te], dim=-1)))) + self.position
        if self.pose_in is not None:
            assert pose is not None, "model.pose_to_expert: pass the grounding head's pose"
            h = h + self.pose_in(pose)[:, None, :]
        for block, cached in zip(self.blocks, kv, strict=True):
            h = block(h, cross_kv=cached, context_bias=bias)
        return self.out(self.norm(h))


def euler_sample(
    expert: ActionExpert,
    hidden: Tensor,
    bias: Tensor,
    noise: Tensor,
    pose: Tensor | None,
    steps: int,
) -> Tensor:
    """Normalised actions: `steps` Euler steps of `expert`'s velocity from t = 1 to t = 0."""
    kv = expert.prepare(hidden)
    dt = -1.0 / steps
    x = noise
    for k in range(steps):
        t = torch.full((noise.shape[0],), 1.0 + k * dt, device=noise.device)
        x = x + dt * expert(x, t, kv, bias, pose)
    return x


def sample_time(batch: int, generator: torch.Generator | None = None) -> Tensor:
    """Flow times ``t ~ Beta(1.5, 1)`` scaled into (0.001, 1) (openpi), ``[batch]``.

    Beta(a, 1) has the CDF x^a, so t = u^(1/a) of a uniform u: seedable by `generator`.
    """
    u = torch.rand(batch, generator=generator)
    return u.pow(1.0 / 1.5) * (1.0 - TIME_MIN) + TIME_MIN


def flow_pair(actions: Tensor, noise: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
    """``x_t = t * noise + (1 - t) * actions`` and its target velocity ``noise - actions``."""
    tt = t[:, None, None]
    return tt * noise + (1.0 - tt) * actions, noise - actions


class UavTrackVLA(nn.Module):
    """The reference model (see the module docstring); :meth:`forward` is the policy."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.hidden
        self.normalizer = Normalizer()
        self.vision = VisualEncoder(cfg)
        self.text: nn.Module | None = None
        if cfg.language:
            self.text = build_text_encoder(cfg.text_encoder, cfg.max_tokens, cfg.pretrained_text)
            if cfg.freeze_text:
                self.text.requires_grad_(False)
                if isinstance(self.text, StaticText):  # its positions are new: they learn
                    self.text.position.requires_grad_(True)
            self.text_proj = nn.Linear(TEXT_WIDTH, d)
        self.state_proj = nn.Linear(STATE_DIM, d)
        # one embedding per modality (visual, instruction, state)
        self.modality = nn.Parameter(torch.empty(3, d))
        nn.init.normal_(self.modality, std=0.02)
        self.fusion = nn.ModuleList(
            Block(d, cfg.heads, cfg.mlp_ratio, cfg.dropout) for _ in range(cfg.fusion_layers)
        )
        self.fusion_norm = nn.LayerNorm(d)
        self.head: GroundingHead | None = GroundingHead(d, cfg.heads) if cfg.aux_head else None
        self.expert = ActionExpert(cfg)

    @property
    def num_visual_tokens(self) -> int:
        """Visual tokens per sample (the paper's 448; N + 3 * ceil(N / 4) here)."""
        return self.vision.num_tokens

    def encode(
        self, visual: Tensor, state: Tensor, ids: Tensor, mask: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Fused tokens ``[B, T, D]`` and their attention bias ``[B, 1, 1, T]``.

        Args:
            visual: The visual tokens ``[B, T_v, D]`` (:class:`VisualEncoder`).
            state: S_t ``[B, 4]``.
            ids: Instruction token ids ``[B, L]``.
            mask: Their attention mask ``[B, L]``.
        """
        b = visual.shape[0]
        parts = [visual + self.modality[0]]
        masks = [torch.ones(b, parts[0].shape[1], dtype=torch.int64, device=visual.device)]
        if self.text is not None:
            words = self.text_proj(self.text(ids, mask)) + self.modality[1]
            parts.append(words)
            masks.append(mask.to(torch.int64))
        s = self.state_proj(self.normalizer.normalize("state", state)) + self.modality[2]
        parts.append(s[:, None, :])
        masks.append(torch.ones(b, 1, dtype=torch.int64, device=visual.device))
        h = torch.cat(parts, dim=1)
        bias = key_bias(torch.cat(masks, dim=1), h.dtype)
        for block in self.fusion:
            h = block(h, bias)
        return self.fusion_norm(h), bias

    def estimate_pose(self, hidden: Tensor, bias: Tensor) -> Tensor | None:
        """The grounding head's normalised P_t estimate ``[B, 4]`` (None without the head)."""
        return None if self.head is None else self.head(hidden, bias)

    def expert_pose(self, estimate: Tensor | None) -> Tensor | None:
        """What the action expert reads of the head's `estimate` (None without the switch).

        With ``model.pose_to_expert``, the estimate detached: the flow loss does not train it.
        """
        return estimate.detach() if self.cfg.pose_to_expert and estimate is not None else None

    def sample(
        self, hidden: Tensor, bias: Tensor, noise: Tensor, pose: Tensor | None = None
    ) -> Tensor:
        """Normalised actions from `noise` by ``euler_steps`` Euler steps from t = 1 to 0.

        `pose`: :meth:`expert_pose` (computed here when None and the expert reads it).
        """
        if pose is None and self.cfg.pose_to_expert:
            pose = self.expert_pose(self.estimate_pose(hidden, bias))
        return euler_sample(self.expert, hidden, bias, noise, pose, self.cfg.euler_steps)

    def forward(
        self, images: Tensor, state: Tensor, ids: Tensor, mask: Tensor, noise: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The policy: actions ``[B, 25, 4]`` and target pose ``[B, 4]``, physical units.

        Without the grounding head the pose is zeros (the export then leaves it out).
        """
        hidden, bias = self.encode(self.vision(images), state, ids, mask)
        estimate = self.estimate_pose(hidden, bias)
        actions = self.sample(hidden, bias, noise, self.expert_pose(estimate))
        if estimate is None:
            pose = torch.zeros(images.shape[0], TARGET_POSE_DIM, device=images.device)
        else:
            pose = self.normalizer.denormalize("target_pose", estimate)
        return self.normalizer.denormalize("actions", actions), pose

    def losses(
        self,
        batch: dict[str, Tensor],
        noise: Tensor,
        t: Tensor,
        pos_weight: float = 2.0,
        flow_weight: float = 0.1,
    ) -> dict[str, Tensor]:
        """``loss = pos_weight * L_pos + flow_weight * L_flow`` and its parts (MSE each).

        Args:
            batch: ``images`` (or the backbone's ``features``, :meth:`VisualEncoder.tokens`),
                ``state``, ``ids``, ``mask``, ``actions`` (physical) and ``target_pose``
                (physical; read only with the grounding head).
            noise: Standard-normal noise ``[B, 25, 4]``.
            t: Flow times ``[B]`` (:func:`sample_time`).
            pos_weight: The weight of L_pos (the paper's 2).
            flow_weight: The weight of L_flow (the paper's 0.1).
        """
        if "features" in batch:
            visual = self.vision.tokens(batch["features"])
        else:
            visual = self.vision(batch["images"])
        hidden, bias = self.encode(visual, batch["state"], batch["ids"], batch["mask"])
        target = self.normalizer.normalize("actions", batch["actions"])
        x_t, u = flow_pair(target, noise, t)
        estimate = self.estimate_pose(hidden, bias)
        read = self.expert_pose(estimate)
        flow = F.mse_loss(self.expert(x_t, t, self.expert.prepare(hidden), bias, read), u)
        out = {"flow": flow}
        if estimate is not None:
            pose = self.normalizer.normalize("target_pose", batch["target_pose"])
            out["pos"] = F.mse_loss(estimate, pose)
            out["loss"] = pos_weight * out["pos"] + flow_weight * flow
        else:
            out["loss"] = flow_weight * flow
        return out


def count_parameters(module: nn.Module) -> dict[str, Any]:
    """Parameters per top-level part, and trainable / all in total."""
    parts = {name: sum(p.numel() for p in m.parameters()) for name, m in module.named_children()}
    total = sum(p.numel() for p in module.parameters())
    trainable = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return {"parts": parts, "total": total, "trainable": trainable}
