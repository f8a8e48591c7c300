"""Where the instruction looks: the fusion's attention of the language tokens over the frame.

The paper's attention figure draws, over the current frame, how much the instruction's tokens
attend to each visual token. :class:`FusionAttention` reads that from an export itself, not
from a checkpoint: it loads a contract-v1 ONNX file written by ``uavtrack export``, finds the
softmax of each fusion layer's self-attention (torch's exporter names every node's module
scope, ``model.fusion.<i>.attn``) and adds those softmaxes to the graph's outputs. So the
picture is of exactly the model that flies, in onnxruntime, without torch.

The fused sequence is laid out as :meth:`UavTrackVLA.encode` builds it: the visual tokens
(the three history frames, compressed, then the current frame's N), the instruction's L
tokens, then the state. Needs ``onnx`` (in ``[train]`` and ``[test]``).
"""

from __future__ import annotations

import ast
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from ..benchmark.onnx_policy import OnnxPolicy
from ..benchmark.policy import PolicyBatch
from ..benchmark.protocol import HISTORY_FRAMES
from ..errors import PolicyContractError

if TYPE_CHECKING:
    import onnx

_SCOPES = "pkg.torch.onnx.name_scopes"


def _fusion_softmaxes(model: onnx.ModelProto) -> list[str]:
    """The outputs of the fusion layers' attention softmaxes, in layer order."""
    found: dict[int, str] = {}
    for node in model.graph.node:
        if node.op_type != "Softmax":
            continue
        scopes = next((p.value for p in node.metadata_props if p.key == _SCOPES), None)
        for scope in ast.literal_eval(scopes) if scopes else ():
            parts = scope.split(".")
            if len(parts) == 4 and parts[:2] == ["model", "fusion"] and parts[3] == "attn":
                found[int(parts[2])] = node.output[0]
    return [found[i] for i in sorted(found)]


def frame_tokens(visual_tokens: int, temporal_compression: bool, ratio: int) -> int:
    """The current frame's token count N, from the number of visual tokens T_v.

    T_v = N + 3 ceil(N / ratio) with temporal compression and 4 N without it (the contract's
    four frames: three history frames and the current one).

    Raises:
        ValueError: no square N gives `visual_tokens`.
    """
    for side in range(1, 64):
        n = side * side
        history = math.ceil(n / ratio) if temporal_compression else n
        if n + (HISTORY_FRAMES - 1) * history == visual_tokens:
            return n
    raise ValueError(f"{visual_tokens} visual tokens fit no square grid of the current frame")


class FusionAttention(OnnxPolicy):
    """An exported reference model that also returns its fusion layers' attention.

    Args:
        path: A ``uavtrack export`` file (contract v1, with ``uavtrack.config``).
        threads: Intra-op threads of onnxruntime; 0 lets onnxruntime choose.

    Raises:
        PolicyContractError: the file is not such an export, has no fusion softmax (not
            exported by ``uavtrack export``), or its model reads no instruction.
    """

    def __init__(self, path: str | Path, threads: int = 0) -> None:
        import onnx
        import onnxruntime as ort

        super().__init__(path, threads=threads)
        meta = self.session.get_modelmeta().custom_metadata_map
        if "uavtrack.config" not in meta:
            raise PolicyContractError(
                str(path), ["no uavtrack.config metadata: not written by uavtrack export"]
            )
        self.config = json.loads(meta["uavtrack.config"])["model"]
        if not self.config.get("language", True):
            raise PolicyContractError(
                str(path), ["its model reads no instruction (model.language = false)"]
            )
        graph = onnx.load(str(path))
        self.layers = _fusion_softmaxes(graph)
        if not self.layers:
            raise PolicyContractError(
                str(path), ["no fusion attention softmax named model.fusion.<i>.attn"]
            )
        for name in self.layers:
            graph.graph.output.append(
                onnx.helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT, None)
            )
        options = ort.SessionOptions()
        options.log_severity_level = 4
        if threads:
            options.intra_op_num_threads = int(threads)
        self._probe = ort.InferenceSession(
            graph.SerializeToString(), sess_options=options, providers=["CPUExecutionProvider"]
        )

    def attention(
        self, batch: PolicyBatch
    ) -> tuple[np.ndarray, np.ndarray | None, list[np.ndarray], np.ndarray]:
        """The policy's outputs and the attention of each fusion layer.

        Returns:
            ``actions`` ``[B, 25, 4]``, ``target_pose`` or None, the layers' attention
            probabilities ``[B, heads, T, T]`` (queries by keys) and the instruction mask
            ``[B, L]``.
        """
        out = self._probe.run([*self._outputs, *self.layers], self._feed(batch))
        k = len(self._outputs)
        pose = out[1] if self.has_target_pose else None
        _, mask = self._token_rows(batch.instructions)  # the rows the feed used (cached)
        return out[0], pose, list(out[k:]), mask

    def language_to_frame(
        self, batch: PolicyBatch, last_layers: int = 2
    ) -> tuple[np.ndarray, np.ndarray]:
        """The instruction's attention over the current frame's tokens for `batch`.

        One call of the graph; :meth:`frame_map` says what comes back.
        """
        _, _, layers, mask = self.attention(batch)
        return self.frame_map(layers, mask, last_layers)

    def frame_map(
        self, layers: list[np.ndarray], mask: np.ndarray, last_layers: int = 2
    ) -> tuple[np.ndarray, np.ndarray]:
        """The instruction's attention over the current frame's tokens, as a grid.

        Averaged over the heads, the instruction's real (unpadded) tokens and the last
        `last_layers` fusion layers, as the paper's figure.

        Args:
            layers: The fusion layers' attention, as :meth:`attention` returns it.
            mask: The instruction mask :meth:`attention` returns with it.
            last_layers: How many of the last layers are averaged.

        Returns:
            The grid ``[B, side, side]`` (row-major over the frame, as the backbone's
            feature map) and the share of the instruction's attention that goes to the
            current frame at all ``[B]``.
        """
        probs = np.mean(np.stack(layers[-last_layers:]), axis=(0, 2))  # [B, T, T]
        words = mask.shape[1]
        visual = probs.shape[-1] - words - 1
        n = frame_tokens(
            visual, bool(self.config["temporal_compression"]), int(self.config["compression_ratio"])
        )
        rows = probs[:, visual : visual + words, visual - n : visual]  # [B, L, N]
        weights = mask.astype(np.float32)[:, :, None]
        per_token = (rows * weights).sum(1) / np.maximum(weights.sum(1), 1.0)  # [B, N]
        side = math.isqrt(n)
        return per_token.reshape(-1, side, side), per_token.sum(1)


# Anchors of a dark-to-bright colour map (near viridis): low attention dark blue, high yellow.
_ANCHORS = np.array(
    [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], np.float32
)


def heat_colors(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] ``[H, W]`` to RGB uint8 ``[H, W, 3]`` along :data:`_ANCHORS`."""
    x = np.clip(values, 0.0, 1.0) * (len(_ANCHORS) - 1)
    lo = np.minimum(np.floor(x).astype(int), len(_ANCHORS) - 2)
    t = (x - lo)[..., None]
    return ((1 - t) * _ANCHORS[lo] + t * _ANCHORS[lo + 1]).astype(np.uint8)


def overlay(frame: np.ndarray, grid: np.ndarray, alpha: float = 0.7) -> Image.Image:
    """The attention `grid` scaled to its maximum, smoothly upsampled and laid over `frame`.

    The colour's weight grows with the attention, so that the frame stays readable where the
    instruction does not look.
    """
    h, w = frame.shape[:2]
    top = float(grid.max())
    scaled = grid / top if top > 0 else np.zeros_like(grid)
    heat = np.asarray(
        Image.fromarray(scaled.astype(np.float32)).resize((w, h), Image.Resampling.BILINEAR)
    )
    weight = alpha * np.clip(heat, 0.0, 1.0)[..., None]
    mixed = (1 - weight) * frame.astype(np.float32) + weight * heat_colors(heat)
    return Image.fromarray(mixed.astype(np.uint8))


def tile_rows(rows: Sequence[Sequence[Image.Image]], gap: int = 4) -> Image.Image:
    """Images laid out in rows (all of one size) on a white sheet."""
    w, h = rows[0][0].size
    cols = max(len(r) for r in rows)
    sheet = Image.new("RGB", (cols * (w + gap) - gap, len(rows) * (h + gap) - gap), "white")
    for i, row in enumerate(rows):
        for j, img in enumerate(row):
            sheet.paste(img, (j * (w + gap), i * (h + gap)))
    return sheet
