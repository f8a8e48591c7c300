"""Policy contract v1: what an exported ``.onnx`` policy must look like (see DESIGN.md).

Inputs, by name (``B`` is a dynamic batch, ``L`` the token count, fixed or dynamic):

* ``images`` uint8 ``[B, 4, 224, 224, 3]``: frames t-3 .. t (black before t = 3)
* ``state`` float32 ``[B, 4]``: the UAV's velocity
* ``instruction_ids`` / ``instruction_mask`` int64 ``[B, L]``
* optional ``noise`` float32 ``[B, 25, 4]``: initial flow-matching noise from the episode seed

Outputs: ``actions`` float32 ``[B, 25, 4]`` (physical units) and optional ``target_pose``
float32 ``[B, 4]``. Metadata: ``uavtrack.contract`` = ``"1"``, ``uavtrack.tokenizer`` (a
Hugging Face ``tokenizers`` JSON) and free-form ``uavtrack.name``.

This module checks a loaded session against that contract and helps exporters meet it
(:func:`word_level_tokenizer`, :func:`add_metadata`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .protocol import (
    ACTION_DIM,
    CHUNK_LEN,
    HISTORY_FRAMES,
    POLICY_FRAME,
    STATE_DIM,
    TARGET_POSE_DIM,
)

CONTRACT_VERSION = "1"
META_CONTRACT, META_TOKENIZER, META_NAME = (
    "uavtrack.contract",
    "uavtrack.tokenizer",
    "uavtrack.name",
)

# name -> (onnxruntime type, dims); "B" must be dynamic, "L" may be anything.
INPUTS: dict[str, tuple[str, tuple[Any, ...]]] = {
    "images": ("tensor(uint8)", ("B", HISTORY_FRAMES, POLICY_FRAME, POLICY_FRAME, 3)),
    "state": ("tensor(float)", ("B", STATE_DIM)),
    "instruction_ids": ("tensor(int64)", ("B", "L")),
    "instruction_mask": ("tensor(int64)", ("B", "L")),
    "noise": ("tensor(float)", ("B", CHUNK_LEN, ACTION_DIM)),
}
OPTIONAL_INPUTS: frozenset[str] = frozenset({"noise"})
OUTPUTS: dict[str, tuple[str, tuple[Any, ...]]] = {
    "actions": ("tensor(float)", ("B", CHUNK_LEN, ACTION_DIM)),
    "target_pose": ("tensor(float)", ("B", TARGET_POSE_DIM)),
}
OPTIONAL_OUTPUTS: frozenset[str] = frozenset({"target_pose"})
_TYPE_NAMES = {"tensor(uint8)": "uint8", "tensor(float)": "float32", "tensor(int64)": "int64"}


def _shape_text(dims: Sequence[Any]) -> str:
    return "[" + ", ".join(str(d) if d is not None else "?" for d in dims) + "]"


def _check_arg(kind: str, arg: Any, want_type: str, want_dims: tuple[Any, ...]) -> list[str]:
    """Mismatches of one graph input or output against its contract entry."""
    problems = []
    where = f"{kind} {arg.name!r}"
    if arg.type != want_type:
        problems.append(
            f"{where} has type {arg.type}; expected {want_type} ({_TYPE_NAMES[want_type]})"
        )
    dims = list(arg.shape or [])
    if len(dims) != len(want_dims):
        problems.append(f"{where} has shape {_shape_text(dims)}; expected {_shape_text(want_dims)}")
        return problems
    fixed = [isinstance(d, int) and d >= 0 for d in dims]
    if want_dims[0] == "B" and fixed[0]:
        problems.append(
            f"{where} has a fixed batch dimension {dims[0]}; expected a dynamic batch "
            "(export with a dynamic first axis)"
        )
    wrong = [
        axis
        for axis, (got, want) in enumerate(zip(dims, want_dims, strict=True))
        if isinstance(want, int) and fixed[axis] and got != want
    ]
    if wrong:
        axes = ", ".join(str(a) for a in wrong)
        problems.append(
            f"{where} has shape {_shape_text(dims)}; expected {_shape_text(want_dims)} "
            f"(axis {axes} differs)"
        )
    return problems


def _check_args(
    kind: str,
    args: dict[str, Any],
    contract: dict[str, tuple[str, tuple[Any, ...]]],
    optional: frozenset[str],
) -> list[str]:
    """Mismatches of a graph's inputs (or outputs) against the contract's entries."""
    problems: list[str] = []
    for name, (want_type, want_dims) in contract.items():
        if name in args:
            problems += _check_arg(kind, args[name], want_type, want_dims)
        elif name not in optional:
            problems.append(
                f"missing {kind} {name!r} ({_TYPE_NAMES[want_type]} {_shape_text(want_dims)})"
            )
    return problems


def check_session(session: Any) -> list[str]:
    """Every way an onnxruntime session departs from contract v1 (empty when it complies).

    Args:
        session: An ``onnxruntime.InferenceSession``.

    Returns:
        One human-readable line per mismatch: missing, unexpected or mistyped inputs and
        outputs, wrong shapes, a fixed batch dimension, missing or unusable metadata.
    """
    inputs = {a.name: a for a in session.get_inputs()}
    problems = _check_args("input", inputs, INPUTS, OPTIONAL_INPUTS)
    for name in sorted(set(inputs) - set(INPUTS)):
        problems.append(f"unexpected input {name!r}; the harness feeds only {', '.join(INPUTS)}")
    outputs = {a.name: a for a in session.get_outputs()}
    problems += _check_args("output", outputs, OUTPUTS, OPTIONAL_OUTPUTS)
    meta = session.get_modelmeta().custom_metadata_map
    version = meta.get(META_CONTRACT)
    if version is None:
        problems.append(f"missing metadata {META_CONTRACT!r}; expected {CONTRACT_VERSION!r}")
    elif version != CONTRACT_VERSION:
        problems.append(
            f"metadata {META_CONTRACT!r} is {version!r}; this harness implements "
            f"{CONTRACT_VERSION!r}"
        )
    if META_TOKENIZER not in meta:
        problems.append(f"missing metadata {META_TOKENIZER!r} (a Hugging Face tokenizers JSON)")
    else:
        try:
            tokenizer = load_tokenizer(meta[META_TOKENIZER])
        except Exception as e:  # tokenizers raises a bare Exception on bad JSON
            problems.append(f"metadata {META_TOKENIZER!r} is not a tokenizers JSON: {e}")
        else:
            problems += _check_tokenizer(tokenizer, inputs.get("instruction_ids"))
    return problems


def _check_tokenizer(tokenizer: Any, ids_input: Any) -> list[str]:
    """Whether the tokenizer encodes every instruction, into a fixed length if the model has one.

    A tokenizer can load and still fail to encode (a WordLevel vocabulary without its unknown
    token), and a fixed token length shorter than an instruction would cut what the policy is
    told; both are found here, at load, rather than at the first step.
    """
    from .prompts import all_prompts

    longest, longest_text = 0, ""
    for prompt in all_prompts():
        try:
            n = len(tokenizer.encode(prompt.text).ids)
        except Exception as e:  # tokenizers raises a bare Exception
            return [
                f"metadata {META_TOKENIZER!r} loads but cannot encode the instruction "
                f"{prompt.text!r}: {e}"
            ]
        if n == 0:
            return [f"metadata {META_TOKENIZER!r} encodes {prompt.text!r} to no tokens"]
        if n > longest:
            longest, longest_text = n, prompt.text
    dims = list(getattr(ids_input, "shape", None) or [])
    length = dims[1] if len(dims) == 2 else None
    if isinstance(length, int) and length < longest:
        return [
            f"input 'instruction_ids' has a fixed length {length}, but the longest instruction "
            f"({longest_text!r}) has {longest} tokens; export with a dynamic length or one "
            f">= {longest}"
        ]
    return []


def load_tokenizer(text: str) -> Any:
    """A ``tokenizers.Tokenizer`` from its JSON text."""
    from tokenizers import Tokenizer

    return Tokenizer.from_str(text)


def word_level_tokenizer(texts: Iterable[str] | None = None) -> str:
    """A small word-level tokenizer over the instruction vocabulary, as JSON text.

    Enough for policies that do not bring a language model's own tokenizer: lower-cased
    words and punctuation, ``[PAD]`` = 0 and ``[UNK]`` = 1.

    Args:
        texts: The texts whose words form the vocabulary; defaults to all 176 instructions.
    """
    from tokenizers import Tokenizer, models, normalizers, pre_tokenizers

    if texts is None:
        from .prompts import all_prompts

        texts = [p.text for p in all_prompts()]
    words = sorted({w for t in texts for w in re.findall(r"\w+|[^\w\s]", t.lower())})
    vocab = {"[PAD]": 0, "[UNK]": 1} | {w: i + 2 for i, w in enumerate(words)}
    tok = Tokenizer(models.WordLevel(vocab=vocab, unk_token="[UNK]"))
    tok.normalizer = normalizers.Lowercase()
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    return tok.to_str()


def add_metadata(
    path: str | Path, tokenizer_json: str, name: str, out: str | Path | None = None
) -> Path:
    """Writes the contract metadata into an exported model (needs the ``onnx`` package).

    The model is written as one self-contained file, as the contract asks: weights that an
    exporter put in a side file (``torch.onnx.export`` writes ``<name>.onnx.data``) are read and
    stored inline, so the side file is no longer needed. Models over 2 GB cannot be inlined
    (a protobuf limit) and raise ``ValueError`` from ``onnx``.

    Args:
        path: The exported ``.onnx`` file.
        tokenizer_json: The tokenizer as JSON text (``Tokenizer.to_str()``).
        name: A free-form model name shown in the result tables.
        out: Where to write; defaults to overwriting `path`.

    Returns:
        The path written.
    """
    import onnx

    model = onnx.load(str(path))
    props = {p.key: p.value for p in model.metadata_props}
    props |= {META_CONTRACT: CONTRACT_VERSION, META_TOKENIZER: tokenizer_json, META_NAME: name}
    del model.metadata_props[:]
    for key, value in props.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    target = Path(out or path)
    onnx.save(model, str(target))
    return target
