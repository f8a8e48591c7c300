"""Tiny contract-v1 ONNX policies built with ``onnx.helper`` (no torch needed).

They exercise the harness end to end and are handy as templates: :func:`constant_policy`
flies a fixed displacement per tick, :func:`velocity_policy` keeps the velocity it reads
from ``state``, and :func:`broken_policy` departs from the contract in chosen ways (one
model per validation error, or several at once). Needs the ``onnx`` package
(``pip install 'uavtrack[test]'``).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .benchmark.contract import CONTRACT_VERSION, META_CONTRACT, META_NAME, META_TOKENIZER
from .benchmark.contract import word_level_tokenizer as _tokenizer

TICK_S = 0.04  # one control tick at 25 Hz
OPSET = 17
DEFECTS: tuple[str, ...] = (
    "missing-input",
    "unexpected-input",
    "wrong-dtype",
    "channels-first",
    "fixed-batch",
    "missing-output",
    "wrong-output-shape",
    "no-metadata",
    "wrong-contract",
    "bad-tokenizer",
    "unencodable-tokenizer",
    "zero-token-length",
    "raises",
    "nan",
)


def _graph_io(defects: set[str], noise: bool, target_pose: bool) -> tuple[list, list]:
    from onnx import TensorProto, helper

    b: Any = 1 if "fixed-batch" in defects else "B"
    images = [b, 4, 3, 224, 224] if "channels-first" in defects else [b, 4, 224, 224, 3]
    state_type = TensorProto.DOUBLE if "wrong-dtype" in defects else TensorProto.FLOAT
    inputs = [
        helper.make_tensor_value_info("images", TensorProto.UINT8, images),
        helper.make_tensor_value_info("state", state_type, [b, 4]),
        helper.make_tensor_value_info(
            "instruction_ids", TensorProto.INT64, [b, 0 if "zero-token-length" in defects else "L"]
        ),
    ]
    if "missing-input" not in defects:
        inputs.append(
            helper.make_tensor_value_info("instruction_mask", TensorProto.INT64, [b, "L"])
        )
    if "unexpected-input" in defects:
        inputs.append(helper.make_tensor_value_info("depth", TensorProto.FLOAT, [b, 224, 224]))
    if noise:
        inputs.append(helper.make_tensor_value_info("noise", TensorProto.FLOAT, [b, 25, 4]))
    name = "action" if "missing-output" in defects else "actions"
    shape = [b, 4, 25] if "wrong-output-shape" in defects else [b, 25, 4]
    outputs = [helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)]
    if target_pose:
        outputs.append(helper.make_tensor_value_info("target_pose", TensorProto.FLOAT, [b, 4]))
    return inputs, outputs


def _build(
    path: str | Path,
    body: list,
    initializers: list,
    name: str,
    defects: Iterable[str] = (),
    noise: bool = False,
    target_pose: bool = False,
    pose_scale: float = 0.0,
) -> Path:
    """Wraps a body computing ``raw`` [B, 25, 4] from ``state`` into a contract model.

    The optional ``target_pose`` output is ``state * pose_scale``.
    """
    import onnx
    from onnx import TensorProto, helper

    defects = set(defects)
    unknown = defects - set(DEFECTS)
    if unknown:
        raise ValueError(f"unknown defects {sorted(unknown)}; expected some of {DEFECTS}")
    inputs, outputs = _graph_io(defects, noise, target_pose)
    nodes = list(body)
    last = "raw"
    if noise:
        zero = helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0])
        initializers = [*initializers, zero]
        nodes += [
            helper.make_node("Mul", ["noise", "zero"], ["noise0"]),
            helper.make_node("Add", [last, "noise0"], ["with_noise"]),
        ]
        last = "with_noise"
    if "raises" in defects:
        bad = helper.make_tensor("bad_shape", TensorProto.INT64, [3], [-1, 25, 4])
        initializers = [*initializers, bad]
        nodes.append(helper.make_node("Reshape", ["state", "bad_shape"], ["reshaped"]))
        last = "reshaped"
    if "wrong-output-shape" in defects:
        nodes.append(helper.make_node("Transpose", [last], ["transposed"], perm=[0, 2, 1]))
        last = "transposed"
    nodes.append(helper.make_node("Identity", [last], [outputs[0].name]))
    if target_pose:
        nodes.append(helper.make_node("Mul", ["state", "pose_scale"], ["target_pose"]))
        scale = helper.make_tensor("pose_scale", TensorProto.FLOAT, [], [pose_scale])
        initializers = [*initializers, scale]
    if "wrong-dtype" in defects:  # the nodes read float state
        for node in nodes:
            node.input[:] = ["state_f" if i == "state" else i for i in node.input]
        nodes.insert(0, helper.make_node("Cast", ["state"], ["state_f"], to=TensorProto.FLOAT))
    graph = helper.make_graph(nodes, name, inputs, outputs, initializer=initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    if "no-metadata" not in defects:
        tokenizer = "not a tokenizer" if "bad-tokenizer" in defects else _tokenizer()
        if "unencodable-tokenizer" in defects:
            tokenizer = _without_unknown_token(_tokenizer(["Track the"]))
        version = "0" if "wrong-contract" in defects else CONTRACT_VERSION
        helper.set_model_props(
            model, {META_CONTRACT: version, META_TOKENIZER: tokenizer, META_NAME: name}
        )
    onnx.checker.check_model(model)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out))
    return out


def _expand_chunk(chunk: np.ndarray) -> tuple[list, list]:
    """Nodes broadcasting a constant [25, 4] chunk to the batch of ``state``."""
    from onnx import TensorProto, helper

    const = helper.make_tensor("chunk", TensorProto.FLOAT, [1, 25, 4], chunk.ravel().tolist())
    tail = helper.make_tensor("tail", TensorProto.INT64, [2], [25, 4])
    nodes = [
        helper.make_node("Shape", ["state"], ["batch"], start=0, end=1),
        helper.make_node("Concat", ["batch", "tail"], ["out_shape"], axis=0),
        helper.make_node("Expand", ["chunk", "out_shape"], ["raw"]),
    ]
    return nodes, [const, tail]


def constant_policy(
    path: str | Path,
    per_tick: Sequence[float] = (0.2, 0.0, 0.0, 0.0),
    *,
    name: str = "constant",
    noise: bool = False,
    target_pose: bool = False,
    nan_pose: bool = False,
    defects: Iterable[str] = (),
) -> Path:
    """A policy that moves `per_tick` ``[dx, dy, dz, dyaw]`` every tick, whatever it sees.

    Args:
        path: Where to write the ``.onnx`` file.
        per_tick: The displacement per control tick (m, rad); tick i gets ``i * per_tick``.
        name: The ``uavtrack.name`` metadata.
        noise: Declare (and ignore) the optional ``noise`` input.
        target_pose: Add the optional ``target_pose`` output (zeros).
        nan_pose: Make that output NaN (valid actions, a broken auxiliary head).
        defects: Contract violations to build in (see :data:`DEFECTS`).
    """
    step = np.asarray(per_tick, dtype=np.float32)
    chunk = np.arange(1, 26, dtype=np.float32)[:, None] * step[None, :]
    if "nan" in set(defects):
        chunk = np.full((25, 4), np.nan, dtype=np.float32)
    nodes, inits = _expand_chunk(chunk)
    scale = float("nan") if nan_pose else 0.0
    return _build(path, nodes, inits, name, defects, noise, target_pose or nan_pose, scale)


def velocity_policy(path: str | Path, *, name: str = "velocity", noise: bool = False) -> Path:
    """A policy that keeps flying at the velocity it reads from ``state``.

    Tick i of the chunk gets ``state * i * 0.04 s``.
    """
    from onnx import TensorProto, helper

    ticks = (np.arange(1, 26, dtype=np.float32) * TICK_S).reshape(1, 25, 1)
    inits = [
        helper.make_tensor("ticks", TensorProto.FLOAT, [1, 25, 1], ticks.ravel().tolist()),
        helper.make_tensor("axis1", TensorProto.INT64, [1], [1]),
    ]
    nodes = [
        helper.make_node("Unsqueeze", ["state", "axis1"], ["state3"]),
        helper.make_node("Mul", ["state3", "ticks"], ["raw"]),
    ]
    return _build(path, nodes, inits, name, (), noise)


def _without_unknown_token(tokenizer_json: str) -> str:
    """A WordLevel tokenizer whose unknown token is missing from its vocabulary.

    It loads, but raises on any word it does not know.
    """
    data = json.loads(tokenizer_json)
    data["model"]["unk_token"] = "[MISSING]"
    return json.dumps(data)


def broken_policy(path: str | Path, defects: str | Iterable[str]) -> Path:
    """A constant policy with the given contract violations built in."""
    chosen = {defects} if isinstance(defects, str) else set(defects)
    return constant_policy(path, name="broken", defects=chosen)
