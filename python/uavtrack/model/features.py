"""The frozen backbone's features, computed once per frame (``train.cache_features``).

With ``model.freeze_vision`` the EfficientNet-Lite0 features of a frame never change, yet
the backbone and the video decoding were half of a training step on this 2-core machine.
:class:`CachedFeatures` runs the backbone once over every frame of a dataset and serves the
dataset's samples with ``features`` ``[B, 4, N, C]`` in place of ``images``; the model starts
from :meth:`~.modeling.VisualEncoder.tokens`, so the training computes exactly the function
it exports. A collected dataset (a :class:`uavtrack.data.SampleReader`) is read one decoded
episode at a time and each frame computed once; its rows' histories are put together from
the episode's frames as the reader does (black before the first frame). Any other dataset
(DAgger rounds, synthetic) has its samples' four frames computed as they come. Features are
stored as float16 (half the memory; a relative rounding of 5e-4, far below what training
resolves), optionally in a folder so that a resumed training does not compute them again.
The backbone runs in onnxruntime (:class:`BackboneSession`), as the export runs it, and
about twice as fast as torch eager on this machine's CPU.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..benchmark.protocol import HISTORY_FRAMES
from .datasets import TrainingDataset, dataset_fingerprint
from .modeling import VisualEncoder

CHUNK = 128  # frames per backbone call


class _PerFrame(torch.nn.Module):
    def __init__(self, encoder: VisualEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.encoder.per_frame(frames)


def frames_session(module: torch.nn.Module, outputs: list[str], threads: int | None = None) -> Any:
    """`module` exported and opened in onnxruntime on the CPU.

    `module` takes uint8 frames ``[T, 224, 224, 3]`` (the input ``frames``, T dynamic) and
    gives `outputs`; the session runs `threads` intra-op threads (default: torch's count).
    """
    import onnxruntime as ort

    from .export import export_graph

    example = torch.zeros((2, 224, 224, 3), dtype=torch.uint8)
    frames = torch.export.Dim("T", min=1, max=4096)
    proto = export_graph(module, (example,), ["frames"], outputs, {"frames": {0: frames}})
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads or torch.get_num_threads()
    options.inter_op_num_threads = 1
    return ort.InferenceSession(
        proto.SerializeToString(), options, providers=["CPUExecutionProvider"]
    )


def run_frames(session: Any, frames: np.ndarray, chunk: int) -> list[np.ndarray]:
    """Every output of `session` on uint8 `frames`, `chunk` frames a call, as float16."""
    parts = [
        session.run(None, {"frames": np.ascontiguousarray(frames[i : i + chunk], np.uint8)})
        for i in range(0, len(frames), chunk)
    ]
    if not parts:
        return [np.zeros((0,), np.float16) for _ in session.get_outputs()]
    n = len(parts[0])
    return [np.concatenate([p[k].astype(np.float16) for p in parts]) for k in range(n)]


class BackboneSession:
    """`encoder`'s frozen backbone, uint8 frames to features, as an onnxruntime session.

    Args:
        encoder: The model's visual encoder (copied to the CPU and exported; the model itself
            is not touched).
        threads: onnxruntime's intra-op threads (default: torch's thread count).
    """

    def __init__(self, encoder: VisualEncoder, threads: int | None = None) -> None:
        module = _PerFrame(copy.deepcopy(encoder).cpu().eval())
        self.session = frames_session(module, ["features"], threads)

    def __call__(self, frames: np.ndarray) -> np.ndarray:
        """float16 ``[T, N, C]`` features of uint8 frames ``[T, 224, 224, 3]``, in chunks."""
        return run_frames(self.session, frames, CHUNK)[0]


class CachedFeatures:
    """`dataset`'s samples with the backbone's ``features`` in place of ``images``.

    Args:
        dataset: A collected dataset (``episode_frames``, ``columns`` ...: read per episode)
            or any :class:`~.datasets.TrainingDataset` (read in batches).
        encoder: The model's visual encoder (its frozen backbone computes the features).
        folder: Where the features are kept between runs (None: in memory only). Reused
            when the dataset's fingerprint and the encoder's config match.
        progress: Show a progress bar.
    """

    def __init__(
        self,
        dataset: TrainingDataset,
        encoder: VisualEncoder,
        folder: Path | None = None,
        progress: bool = True,
    ) -> None:
        self.dataset = dataset
        self.per_frame = hasattr(dataset, "episode_frames")
        backbone = BackboneSession(encoder)
        self.black = backbone(np.zeros((1, 224, 224, 3), dtype=np.uint8))[0]
        key = {
            "dataset": dataset_fingerprint(dataset),
            "vision": [encoder.cfg.image_size, encoder.cfg.vision_stage],
        }
        digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode())
        path = folder / f"features-{digest.hexdigest()[:16]}.npy" if folder else None
        if path is not None and path.is_file():
            self.features = np.load(path, mmap_mode="r")
        else:
            self.features = self._compute(backbone, encoder.tokens_per_frame, progress)
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(".tmp.npy")
                np.save(tmp, self.features)
                tmp.replace(path)

    def _compute(self, backbone: BackboneSession, tokens: int, progress: bool) -> np.ndarray:
        from tqdm import tqdm

        ds = self.dataset
        n = len(ds)
        shape = (tokens, self.black.shape[-1])
        if self.per_frame:  # one feature per row: the row's own (current) frame
            out = np.empty((n, *shape), dtype=np.float16)
            bar = tqdm(total=n, disable=not progress, unit="frame", desc="backbone features")
            for k in range(ds.num_episodes):  # type: ignore[attr-defined]
                rows = ds.episode_rows(k)  # type: ignore[attr-defined]
                out[rows.start : rows.stop] = backbone(ds.episode_frames(k))  # type: ignore[attr-defined]
                bar.update(len(rows))
            bar.close()
            return out
        out = np.empty((n, HISTORY_FRAMES, *shape), dtype=np.float16)
        for start in range(0, n, CHUNK // HISTORY_FRAMES):
            idx = np.arange(start, min(n, start + CHUNK // HISTORY_FRAMES))
            images = ds.batch(idx)["images"]
            flat = backbone(images.reshape(-1, *images.shape[2:]))
            out[idx] = flat.reshape(len(idx), HISTORY_FRAMES, *shape)
        return out

    def __len__(self) -> int:
        return len(self.dataset)

    def _history(self, rows: np.ndarray) -> np.ndarray:
        """float16 ``[B, 4, N, C]``: each row's frames t-3 .. t (black before the first)."""
        ds = self.dataset
        frame = ds.row_frame[rows]  # type: ignore[attr-defined]
        out = np.empty((len(rows), HISTORY_FRAMES, *self.black.shape), dtype=np.float16)
        for j in range(HISTORY_FRAMES):
            back = HISTORY_FRAMES - 1 - j  # frame t - back is row - back of the same episode
            inside = frame >= back
            out[:, j] = self.black
            out[inside, j] = self.features[rows[inside] - back]
        return out

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Samples `indices` as the dataset serves them, ``features`` for ``images``."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if not self.per_frame:
            out = {k: v for k, v in self.dataset.batch(idx).items() if k != "images"}
            out["features"] = np.asarray(self.features[idx])
            return out
        ds = self.dataset
        out = {key: col[idx] for key, col in ds.columns.items()}  # type: ignore[attr-defined]
        tasks = ds.columns["task_index"][idx]  # type: ignore[attr-defined]
        out["instruction"] = [ds.tasks[int(t)] for t in tasks]  # type: ignore[attr-defined]
        out["features"] = self._history(idx)
        return out

    def fingerprint(self) -> dict[str, Any]:
        """The dataset's fingerprint (the features are a function of it and the weights)."""
        return dataset_fingerprint(self.dataset)
