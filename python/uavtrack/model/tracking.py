"""The tracking model: the dense grounding head, read by a flow-matching action expert.

The end-to-end policy of issue 26 under contract v1 (four frames, S_t, the instruction's
MiniLM tokens, noise; actions and P_t out). In order:

1. The frozen EfficientNet-Lite0 on the current 224 px frame gives its stride-16 and stride-8
   maps, and the trained :class:`~.grounding.DenseGroundingHead` (frozen here) scores every
   cell for the named target and regresses P_t per cell.
2. The estimate: P_t at the winning cell ("not in view": no pose), with the winning
   probability; it is one context token and, as ``pose_to_expert``, added to every action
   token.
3. The context: the head's instruction-conditioned map and the backbone's stride-16 map,
   pooled 2 x 2 to 7 x 7 = 49 tokens (where the target is, and what surrounds the UAV), the
   estimate's token, S_t's token and the instruction's pooled vector, fused by transformer
   blocks.
4. The reference model's action expert (flow matching, 10 Euler steps), trained on the
   expert's plan, so that the actions keep the expert's way of flying (its clearance from
   obstacles included) while the grounding says where to go.

Training (:mod:`.tracking_training`) drops S_t's token in a share of samples (a learned
"no state" vector in its place) so that the chunk is not a copy of S_t, and replaces the
head's estimate in a share of samples by the true P_t with noise, or by "not in view", so
that the expert learns to fly on an estimate with the errors of closed loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..benchmark.protocol import STATE_DIM, TARGET_POSE_DIM
from .configuration import ModelConfig
from .grounding import (
    COARSE_CHANNELS,
    GRID,
    NO_LANGUAGE,
    DenseGroundingHead,
    GroundingBackbone,
    estimate,
)
from .layers import Block, keep_unread_inputs, key_bias
from .modeling import ActionExpert, euler_sample
from .normalization import Normalizer
from .text import build_text_encoder, tokenizer_json

TEXT_TOKENS = ModelConfig.max_tokens  # the exported tokenizer's truncation
POOL = 2  # the context map: 14 x 14 cells pooled 2 x 2
CONTEXT_SIDE = GRID // POOL
ESTIMATE_DIM = TARGET_POSE_DIM + 2  # normalised pose, "not in view", winning probability


@dataclass(frozen=True)
class TrackingConfig:
    """The tracking model's architecture and its training-time augmentation."""

    head_width: int = 128
    hidden: int = 128
    fusion_layers: int = 2
    heads: int = 4
    action_layers: int = 3
    euler_steps: int = 10
    state_dropout: float = 0.3  # share of samples whose S_t token is the learned blank
    truth_share: float = 0.5  # share of in-view samples flown on the true P_t with noise
    pose_noise_m: float = 1.5  # that noise: sigma drawn in [0, this] per sample
    absent_share: float = 0.1  # share of samples told "not in view"
    # The ablation of the grounding (the paper's "without the auxiliary head"): off, the
    # expert reads the backbone's map, S_t and the instruction only, not the head's map nor
    # its estimate (which is still the policy's P_t output).
    read_grounding: bool = True
    # The ablation of language: off, every instruction is NO_LANGUAGE (its head trained so:
    # scripts/grounding.py --no-language); the contract's instruction inputs go unread.
    read_language: bool = True


class TrackingVLA(nn.Module):
    """The tracking model (see the module docstring); :meth:`forward` is the policy.

    Args:
        cfg: The architecture.
        pretrained: Load the backbone's and the text table's weights (off: tests, or a
            checkpoint that brings its own).
    """

    def __init__(self, cfg: TrackingConfig, pretrained: bool = True) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.hidden
        self.backbone = GroundingBackbone(pretrained)
        self.text = build_text_encoder("static", TEXT_TOKENS, pretrained).requires_grad_(False)
        self.head = DenseGroundingHead(cfg.head_width).requires_grad_(False)
        self.normalizer = Normalizer()
        read_width = cfg.head_width if cfg.read_grounding else 0
        self.context_in = nn.Linear(read_width + COARSE_CHANNELS, d)
        self.context_position = nn.Parameter(torch.empty(1, CONTEXT_SIDE * CONTEXT_SIDE, d))
        nn.init.normal_(self.context_position, std=0.02)
        self.estimate_in = nn.Linear(ESTIMATE_DIM, d) if cfg.read_grounding else None
        self.state_in = nn.Linear(STATE_DIM, d)
        self.no_state = nn.Parameter(torch.zeros(d))
        self.instruction_in = nn.Linear(cfg.head_width, d)
        self.fusion = nn.ModuleList(Block(d, cfg.heads, 4) for _ in range(cfg.fusion_layers))
        self.fusion_norm = nn.LayerNorm(d)
        expert_cfg = ModelConfig(
            hidden=d,
            action_hidden=d,
            heads=cfg.heads,
            action_layers=cfg.action_layers,
            pose_to_expert=cfg.read_grounding,
            euler_steps=cfg.euler_steps,
        )
        self.expert = ActionExpert(expert_cfg)
        if not cfg.read_language:
            from tokenizers import Tokenizer

            ids = Tokenizer.from_str(tokenizer_json(TEXT_TOKENS)).encode(NO_LANGUAGE).ids
            self.register_buffer("no_language", torch.tensor([ids]), persistent=False)

    def instruction(self, ids: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        """The instruction's token vectors ``[B, L, 384]`` and mask.

        Without language, those of the one text :data:`~.grounding.NO_LANGUAGE`, whatever
        the ids.
        """
        if self.cfg.read_language:
            return self.text(ids, mask), mask
        no_language: Tensor = self.no_language  # type: ignore[assignment]
        const = no_language.expand(ids.shape[0], -1)
        return self.text(const, torch.ones_like(const)), torch.ones_like(const)

    def train(self, mode: bool = True) -> TrackingVLA:
        """As ``nn.Module.train``; the frozen backbone, text table and head stay in eval."""
        super().train(mode)
        for frozen in (self.backbone, self.text, self.head):
            frozen.eval()
        return self

    def perceive(
        self, frames: Tensor, ids: Tensor, mask: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """The frozen part on uint8 frames ``[B, 224, 224, 3]`` and the instruction's ids.

        The backbone and the text table, then :meth:`read`.
        """
        coarse, fine = self.backbone(frames)
        return self.read(coarse, fine, *self.instruction(ids, mask))

    def read(
        self, coarse: Tensor, fine: Tensor, tokens: Tensor, mask: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """What the expert reads of frames with backbone maps `coarse` and `fine`.

        Args:
            coarse: Stride-16 features ``[B, 112, 14, 14]``.
            fine: Stride-8 features ``[B, 40, 28, 28]``.
            tokens: The instruction's token vectors ``[B, L, 384]``.
            mask: Their mask ``[B, L]``.

        Returns:
            The context map ``[B, head_width + 112, 7, 7]``, the winning class ``[B]`` (a cell
            or ABSENT), the head's estimate ``[B, 4]`` (physical units, NaN where "not in
            view"), its winning probability ``[B]`` and the instruction's pooled vector
            ``[B, head_width]``.
        """
        scores, poses, head_map = self.head.maps(coarse, fine, tokens, mask)
        classes, pose = estimate(scores, poses)
        confidence = torch.softmax(scores, dim=1).amax(dim=1)
        context = F.avg_pool2d(torch.cat([head_map, coarse.to(head_map.dtype)], dim=1), POOL)
        return context, classes, pose, confidence, self.head.text(tokens, mask)

    def estimate_vector(self, pose: Tensor, confidence: Tensor) -> tuple[Tensor, Tensor]:
        """The estimate's token inputs ``[B, 6]`` and the normalised pose ``[B, 4]``.

        A pose with a NaN is "not in view": its normalised pose is zeros and its flag 1.
        """
        absent = ~torch.isfinite(pose).all(dim=1, keepdim=True)
        norm = self.normalizer.normalize("target_pose", torch.where(absent, 0.0, pose))
        norm = torch.where(absent, 0.0, norm)
        flags = torch.cat([absent.to(norm.dtype), confidence[:, None]], dim=1)
        return torch.cat([norm, flags], dim=1), norm

    def encode(
        self,
        context: Tensor,
        estimate_vector: Tensor,
        state: Tensor,
        instruction: Tensor,
        drop_state: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Fused context tokens ``[B, 52, D]`` (51 without the grounding) and their bias.

        Args:
            context: The context map ``[B, C, 7, 7]`` (:meth:`read`).
            estimate_vector: :meth:`estimate_vector`'s first output.
            state: S_t ``[B, 4]``, physical.
            instruction: The instruction's pooled vector.
            drop_state: ``[B]`` bool: samples whose S_t token is the learned blank.
        """
        if not self.cfg.read_grounding:  # the backbone's channels only, no estimate token
            context = context[:, -COARSE_CHANNELS:]
        v = self.context_in(context.flatten(2).transpose(1, 2)) + self.context_position
        s = self.state_in(self.normalizer.normalize("state", state))
        if drop_state is not None:
            s = torch.where(drop_state[:, None], self.no_state.expand_as(s), s)
        extra = [s, self.instruction_in(instruction)]
        if self.estimate_in is not None:
            extra.insert(0, self.estimate_in(estimate_vector))
        h = torch.cat([v, torch.stack(extra, dim=1)], dim=1)
        bias = key_bias(torch.ones(h.shape[:2], dtype=torch.int64, device=h.device), h.dtype)
        for block in self.fusion:
            h = block(h, bias)
        return self.fusion_norm(h), bias

    def forward(
        self,
        images: Tensor,
        state: Tensor,
        instruction_ids: Tensor,
        instruction_mask: Tensor,
        noise: Tensor,
    ) -> tuple[Tensor, Tensor]:
        """The policy: actions ``[B, 25, 4]`` and P_t ``[B, 4]`` (NaN: "not in view")."""
        if not self.cfg.read_language:  # the contract's inputs stay in the graph, unread
            state = keep_unread_inputs(state, instruction_ids, instruction_mask)
        context, _, pose, confidence, instruction = self.perceive(
            images[:, -1], instruction_ids, instruction_mask
        )
        return self.act(context, pose, confidence, instruction, state, noise), pose

    def act(
        self,
        context: Tensor,
        pose: Tensor,
        confidence: Tensor,
        instruction: Tensor,
        state: Tensor,
        noise: Tensor,
    ) -> Tensor:
        """Physical actions ``[B, 25, 4]`` from what :meth:`read` gave, S_t and the noise."""
        vector, norm = self.estimate_vector(pose, confidence)
        hidden, bias = self.encode(context, vector, state, instruction)
        actions = euler_sample(self.expert, hidden, bias, noise, norm, self.cfg.euler_steps)
        return self.normalizer.denormalize("actions", actions)
