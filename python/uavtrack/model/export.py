"""Export of the reference model to one ONNX file under contract v1, with a parity check.

:func:`export_model` writes the graph (dynamic batch and token length, the 10 Euler steps
unrolled, normalisation inside), stores the MiniLM tokenizer and the metadata
(``uavtrack.name``, ``uavtrack.config``, ``uavtrack.dataset``) and then runs
:func:`parity` on fixed inputs and noise: the largest absolute difference between torch and
onnxruntime on ``actions`` and ``target_pose`` must stay within the config's
``export.tolerance`` (default 1e-3: a millimetre, a milliradian), else :class:`ParityError`.
``uavtrack export CHECKPOINT --out model.onnx`` is :func:`cmd_export`.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from ..benchmark.contract import META_NAME, add_metadata
from ..benchmark.protocol import ACTION_DIM, CHUNK_LEN, HISTORY_FRAMES, POLICY_FRAME, STATE_DIM
from ..errors import UavTrackError
from .configuration import Config
from .layers import keep_unread_inputs
from .modeling import UavTrackVLA
from .text import tokenizer_json

META_CONFIG, META_DATASET, META_PARITY = "uavtrack.config", "uavtrack.dataset", "uavtrack.parity"
INPUT_NAMES = ("images", "state", "instruction_ids", "instruction_mask", "noise")


class ParityError(UavTrackError, RuntimeError):
    """onnxruntime's outputs of an export differ from torch's by more than the tolerance."""


class ContractModule(nn.Module):
    """The model with the contract's input names and outputs (no pose without the head)."""

    def __init__(self, model: UavTrackVLA) -> None:
        super().__init__()
        self.model = model

    def forward(
        self,
        images: Tensor,
        state: Tensor,
        instruction_ids: Tensor,
        instruction_mask: Tensor,
        noise: Tensor,
    ) -> tuple[Tensor, ...]:
        """``(actions,)`` or ``(actions, target_pose)``."""
        if self.model.text is None:
            # w/o language: the contract's inputs stay in the graph, read but unused
            state = keep_unread_inputs(state, instruction_ids, instruction_mask)
        actions, pose = self.model(images, state, instruction_ids, instruction_mask, noise)
        return (actions,) if self.model.head is None else (actions, pose)


def example_inputs(batch: int, tokens: int, seed: int = 0) -> tuple[Tensor, ...]:
    """Fixed contract inputs: random frames (the first black), state, ids, mask and noise."""
    g = torch.Generator().manual_seed(seed)
    images = torch.randint(
        0, 256, (batch, HISTORY_FRAMES, POLICY_FRAME, POLICY_FRAME, 3), generator=g
    ).to(torch.uint8)
    images[:, 0] = 0
    state = torch.randn(batch, STATE_DIM, generator=g)
    ids = torch.randint(1000, 3000, (batch, tokens), generator=g)
    mask = torch.ones(batch, tokens, dtype=torch.int64)
    mask[0, tokens - 2 :] = 0
    noise = torch.randn(batch, CHUNK_LEN, ACTION_DIM, generator=g)
    return images, state, ids, mask, noise


@dataclass(frozen=True)
class ParityResult:
    """The largest absolute differences torch vs onnxruntime, and the tolerance."""

    actions: float
    target_pose: float | None
    tolerance: float

    @property
    def ok(self) -> bool:
        """Whether both differences are within the tolerance."""
        worst = max(self.actions, self.target_pose or 0.0)
        return bool(np.isfinite(worst) and worst <= self.tolerance)

    def text(self) -> str:
        """One line for the log."""
        pose = "" if self.target_pose is None else f", target_pose {self.target_pose:.2e}"
        return (
            f"parity torch vs onnxruntime: actions {self.actions:.2e}{pose} "
            f"(tolerance {self.tolerance:.0e})"
        )


def parity(
    model: nn.Module, path: str | Path, tolerance: float, batch: int = 2, tokens: int = 13
) -> ParityResult:
    """The largest differences between torch and onnxruntime on fixed inputs and noise.

    `model` is a :class:`UavTrackVLA` or any module with the contract's inputs and outputs
    (the tracking model); NaN where both give NaN counts as no difference.
    """
    import onnxruntime as ort

    inputs = example_inputs(batch, tokens, seed=1)
    module = ContractModule(model) if isinstance(model, UavTrackVLA) else model
    with torch.no_grad():
        want = module.eval()(*inputs)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(None, {n: x.numpy() for n, x in zip(INPUT_NAMES, inputs, strict=True)})
    diffs = []
    for g, w in zip(got, want, strict=True):
        both_nan = np.isnan(g) & np.isnan(w.numpy())
        diffs.append(float(np.where(both_nan, 0.0, np.abs(g - w.numpy())).max()))
    return ParityResult(diffs[0], diffs[1] if len(diffs) > 1 else None, tolerance)


MAX_IR_VERSION = 9  # what onnxruntime 1.17 (pyproject's lowest) loads


def export_graph(
    module: nn.Module,
    example: tuple[Tensor, ...],
    input_names: list[str],
    output_names: list[str],
    dynamic_shapes: dict[str, dict[int, Any]],
    opset: int | None = None,
) -> Any:
    """`module` exported by torch's dynamo exporter as an ``onnx.ModelProto`` (weights inline).

    The proto declares IR version :data:`MAX_IR_VERSION` at most: torch writes IR 10, and
    onnxruntime 1.17, the oldest we support, reads up to IR 9, which covers opset 18 and a
    graph without local functions (the dynamo export inlines them).
    """
    import onnx

    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        # the exporter's notes on merged axis names and on torchvision's absent ops
        warnings.filterwarnings("ignore", category=UserWarning)
        logging.getLogger("torch.onnx").setLevel(logging.ERROR)
        raw = Path(tmp) / "raw.onnx"
        torch.onnx.export(
            module,
            example,
            str(raw),
            input_names=input_names,
            output_names=output_names,
            dynamic_shapes=dynamic_shapes,
            opset_version=opset,
            dynamo=True,
            external_data=False,
            verbose=False,
        )
        proto = onnx.load(str(raw))
    proto.ir_version = min(proto.ir_version, MAX_IR_VERSION)
    return proto


def export_model(
    model: UavTrackVLA,
    out: str | Path,
    config: Config,
    dataset: dict[str, Any] | None = None,
    check: bool = True,
) -> ParityResult | None:
    """Writes `model` as a contract-v1 ONNX file and checks it against torch.

    Args:
        model: The model (its weights as exported: pass the EMA weights).
        out: The ``.onnx`` file to write (one file, weights inline).
        config: The training config (stored as ``uavtrack.config``; name, opset, tolerance).
        dataset: What the model was trained on (stored as ``uavtrack.dataset``), e.g. the
            dataset fingerprint.
        check: Run :func:`parity` and raise :class:`ParityError` above the tolerance.

    Returns:
        The parity result (None without the check).
    """
    model = model.eval()
    outputs = ["actions"] + (["target_pose"] if model.head is not None else [])
    extra = {META_CONFIG: json.dumps(config.to_dict()), META_DATASET: json.dumps(dataset or {})}
    return write_contract(
        ContractModule(model).eval(),
        out,
        outputs,
        config.name,
        config.model.max_tokens,
        extra,
        opset=config.export.opset,
        tolerance=config.export.tolerance if check else None,
    )


def write_contract(
    module: nn.Module,
    out: str | Path,
    outputs: list[str],
    name: str,
    max_tokens: int,
    metadata: dict[str, str],
    opset: int | None = None,
    tolerance: float | None = 1e-3,
) -> ParityResult | None:
    """Writes a module with the contract-v1 inputs as one ONNX file, checked for parity.

    Args:
        module: Takes ``images, state, instruction_ids, instruction_mask, noise``; gives
            `outputs` (``actions`` and optionally ``target_pose``).
        out: The ``.onnx`` file to write.
        outputs: The output names.
        name: ``uavtrack.name``.
        max_tokens: The tokenizer's truncation (stored as ``uavtrack.tokenizer``).
        metadata: More metadata entries.
        opset: The ONNX opset (None: the exporter's).
        tolerance: :func:`parity`'s tolerance (None: no check).

    Raises:
        ParityError: onnxruntime departs from torch by more than `tolerance`.
    """
    import onnx

    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    batch = torch.export.Dim("B", min=1, max=4096)
    length = torch.export.Dim("L", min=1, max=max_tokens)
    dynamic = {
        "images": {0: batch},
        "state": {0: batch},
        "instruction_ids": {0: batch, 1: length},
        "instruction_mask": {0: batch, 1: length},
        "noise": {0: batch},
    }
    proto = export_graph(module, example_inputs(2, 13), list(INPUT_NAMES), outputs, dynamic, opset)
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "raw.onnx"
        onnx.save(proto, str(raw))
        add_metadata(raw, tokenizer_json(max_tokens), name, out=target)
    if tolerance is None:
        return None
    result = parity(module, target, tolerance)
    if not result.ok:
        raise ParityError(f"{target}: {result.text()}; the export departs from the model")
    _set_meta(target, META_PARITY, result.text())
    return result


def _set_meta(path: Path, key: str, value: str) -> None:
    import onnx

    proto = onnx.load(str(path))
    props = {p.key: p.value for p in proto.metadata_props} | {key: value}
    del proto.metadata_props[:]
    for k, v in props.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.save(proto, str(path))


def read_metadata(path: str | Path) -> dict[str, str]:
    """The custom metadata of an exported file (as onnxruntime reads it)."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    meta: dict[str, str] = session.get_modelmeta().custom_metadata_map
    return meta


def cmd_export(args: argparse.Namespace) -> int:
    """``uavtrack export CHECKPOINT --out model.onnx``: the EMA weights, checked for parity."""
    from .checkpoint import load_checkpoint

    if args.threads:
        torch.set_num_threads(args.threads)
    ckpt = load_checkpoint(args.checkpoint)
    model = ckpt.model(ema=not args.raw_weights)
    out = Path(args.out)
    result = export_model(model, out, ckpt.config, ckpt.dataset, check=not args.no_check)
    size = os.path.getsize(out) / 2**20
    name = read_metadata(out).get(META_NAME, "")
    print(f"wrote {out} ({size:.1f} MiB, {name!r}, step {ckpt.step})")
    if result is not None:
        print(result.text())
    return 0
