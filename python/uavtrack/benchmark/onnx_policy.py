"""ONNX policies under contract v1, run in onnxruntime.

:class:`OnnxPolicy` loads any ``.onnx`` file and validates it against the contract at load,
reporting every mismatch at once; it is a :class:`uavtrack.Policy` like any other.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidParameterError, PolicyContractError, PolicyLoadError, PolicyRuntimeError
from .contract import META_NAME, META_TOKENIZER, check_session, load_tokenizer
from .policy import BUNDLED_POLICIES, PolicyBatch, PolicyInputs
from .scoring import BUILTIN_POLICIES
from .servo import SERVO_USAGE

# Execution providers per device name, best first; the CPU provider is always the fallback.
DEVICES: dict[str, tuple[str, ...]] = {
    "cpu": ("CPUExecutionProvider",),
    "cuda": ("CUDAExecutionProvider", "CPUExecutionProvider"),
    "tensorrt": ("TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"),
}


def _providers(device: str | list[str]) -> list[str]:
    import onnxruntime as ort

    wanted = list(DEVICES[device]) if isinstance(device, str) and device in DEVICES else device
    if isinstance(wanted, str):
        raise InvalidParameterError(
            f"unknown device {device!r}; expected one of {', '.join(DEVICES)} "
            "or a list of onnxruntime execution providers"
        )
    available = ort.get_available_providers()
    missing = [p for p in wanted if p not in available]
    if missing:
        hint = (
            " (install onnxruntime-gpu)"
            if any("CUDA" in p or "Tensorrt" in p for p in missing)
            else ""
        )
        raise PolicyLoadError(
            f"execution provider {', '.join(missing)} is not available{hint}; "
            f"this onnxruntime has {', '.join(available)}"
        )
    return list(wanted)


class OnnxPolicy:
    """An ONNX policy under contract v1, run in onnxruntime.

    Args:
        path: The ``.onnx`` file.
        device: ``"cpu"`` (default), ``"cuda"``, ``"tensorrt"``, or an explicit list of
            onnxruntime execution providers.
        threads: Intra-op threads of onnxruntime; 0 lets onnxruntime choose.

    Raises:
        PolicyLoadError: the file is missing, is not ONNX, or the device is not available.
        PolicyContractError: inputs, outputs, dtypes, shapes or metadata depart from the
            contract; the message lists every mismatch.
    """

    def __init__(self, path: str | Path, device: str | list[str] = "cpu", threads: int = 0):
        import onnxruntime as ort

        p = Path(path)
        if not p.is_file():
            raise PolicyLoadError(
                f"policy {str(path)!r} is not a file; expected an .onnx model or one of "
                f"{', '.join((*BUILTIN_POLICIES, SERVO_USAGE, *BUNDLED_POLICIES))}"
            )
        options = ort.SessionOptions()
        options.log_severity_level = 4  # errors reach the caller as exceptions, not logs
        if threads:
            options.intra_op_num_threads = int(threads)
        try:
            self.session = ort.InferenceSession(
                str(p), sess_options=options, providers=_providers(device)
            )
        except PolicyLoadError:
            raise
        except Exception as e:  # onnxruntime raises its own exception types per failure
            reason = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise PolicyLoadError(f"{p} is not a loadable ONNX model: {reason}") from e
        problems = check_session(self.session)
        if problems:
            raise PolicyContractError(str(p), problems)
        meta = self.session.get_modelmeta().custom_metadata_map
        self.name = meta.get(META_NAME) or p.stem
        self.source = str(p)
        self.tokenizer = load_tokenizer(meta[META_TOKENIZER])
        inputs = {a.name: a for a in self.session.get_inputs()}
        outputs = {a.name for a in self.session.get_outputs()}
        length = inputs["instruction_ids"].shape[1]
        self.token_length: int | None = length if isinstance(length, int) and length > 0 else None
        padding = self.tokenizer.padding
        self.pad_id = int(padding["pad_id"]) if padding else 0
        self.inputs = PolicyInputs(images=True, noise="noise" in inputs)
        self.has_target_pose = "target_pose" in outputs
        self._outputs = ["actions"] + (["target_pose"] if self.has_target_pose else [])
        self._tokens: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        # The padded [B, L] rows per batch of instructions: in latency mode the same episode's
        # instruction comes every step, so the batch is built once, not per step.
        self._rows: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}
        self.metadata: dict[str, Any] = {
            "sha256": _sha256(p),
            "providers": self.session.get_providers(),
            "noise": self.inputs.noise,
            "target_pose": self.has_target_pose,
            "token_length": self.token_length,
        }

    def tokenize(self, text: str) -> tuple[np.ndarray, np.ndarray]:
        """Token ids and mask of one instruction, int64 ``[L]`` (padded / cut to a fixed L).

        Each text is encoded once: the suites repeat a few dozen instructions.
        """
        cached = self._tokens.get(text)
        if cached is not None:
            return cached
        enc = self.tokenizer.encode(text)
        ids = np.asarray(enc.ids, dtype=np.int64)
        mask = np.asarray(enc.attention_mask, dtype=np.int64)
        if self.token_length is not None:
            ids, mask = (a[0] for a in pad_tokens([ids], [mask], self.pad_id, self.token_length))
        self._tokens[text] = (ids, mask)
        return ids, mask

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, np.ndarray | None]:
        """One batched ``session.run``: ``actions`` ``[B, 25, 4]`` and ``target_pose`` or None.

        Raises:
            PolicyRuntimeError: the model raised in onnxruntime.
        """
        feed = self._feed(batch)
        try:
            out = self.session.run(self._outputs, feed)
        except Exception as e:  # onnxruntime's own error types
            raise PolicyRuntimeError(
                f"policy {self.name!r} raised in session.run: {str(e).strip()}"
            ) from e
        return out[0], out[1] if self.has_target_pose else None

    def _feed(self, batch: PolicyBatch) -> dict[str, np.ndarray | None]:
        """The contract's inputs for `batch`: its frames, state, padded tokens and noise."""
        ids, mask = self._token_rows(batch.instructions)
        feed: dict[str, np.ndarray | None] = {
            "images": batch.images,
            "state": batch.state,
            "instruction_ids": ids,
            "instruction_mask": mask,
        }
        if self.inputs.noise:
            feed["noise"] = batch.noise
        return feed

    def _token_rows(self, texts: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        rows = self._rows.get(texts)
        if rows is None:
            if len(self._rows) >= 1024:  # batch mode's mixes of episodes vary; stay bounded
                self._rows.clear()
            tokens = [self.tokenize(text) for text in texts]
            rows = pad_tokens(
                [t[0] for t in tokens], [t[1] for t in tokens], self.pad_id, self.token_length
            )
            self._rows[texts] = rows
        return rows


def _sha256(path: Path) -> str:
    """The file's SHA-256, so that a resumed run can tell that the model is the same."""
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def pad_tokens(
    ids: list[np.ndarray], masks: list[np.ndarray], pad_id: int, length: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Stacks token rows into ``[B, L]``: padded (mask 0) or cut to `length`, else the longest."""
    n = length if length is not None else max((len(i) for i in ids), default=0)
    out_ids = np.full((len(ids), n), pad_id, dtype=np.int64)
    out_mask = np.zeros((len(ids), n), dtype=np.int64)
    for row, (i, m) in enumerate(zip(ids, masks, strict=True)):
        k = min(n, len(i))
        out_ids[row, :k] = i[:k]
        out_mask[row, :k] = m[:k]
    return out_ids, out_mask
