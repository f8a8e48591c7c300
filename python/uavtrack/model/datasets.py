"""What the trainer reads: the :class:`TrainingDataset` protocol, and a synthetic one for tests.

A training dataset has a length and ``batch(indices)``, which returns stacked samples with
the keys of ``uavtrack.data.LeRobotReader``: ``images`` uint8 [B, 4, 224, 224, 3] (frames
t-3 .. t, black before t = 3), ``state`` float32 [B, 4], ``actions`` float32 [B, 25, 4],
optionally ``plan`` float32 [B, 25, 4] (the continuous plan), ``target_pose`` float32 [B, 4],
and ``instruction`` (B strings). The folders of a config are opened with
:func:`open_datasets` and served as one (:class:`ConcatDataset`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..benchmark.protocol import ACTION_DIM, CHUNK_LEN, HISTORY_FRAMES, POLICY_FRAME, STATE_DIM
from ..errors import InvalidParameterError

REQUIRED_KEYS = ("images", "state", "actions", "instruction")


@runtime_checkable
class TrainingDataset(Protocol):
    """Random access to stacked training samples."""

    def __len__(self) -> int:
        """The number of samples."""
        ...

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Samples `indices` stacked along a first axis (``instruction``: a list of str)."""
        ...


class SyntheticDataset:
    """A deterministic synthetic dataset: sample `i` is a function of `(seed, i)` alone.

    Frames are a few coloured rectangles on a grey letterboxed background (black before
    t = 3 for the first rows of each episode), the target pose moves with the rectangle, and
    the actions are a straight line towards it, so that a model can fit something.

    Args:
        rows: Number of samples.
        seed: Seeds every sample.
        episode_length: Rows per synthetic episode (for the black history frames).
    """

    def __init__(self, rows: int = 64, seed: int = 0, episode_length: int = 16) -> None:
        from ..benchmark.prompts import seen_prompts

        self.rows, self.seed, self.episode_length = rows, seed, episode_length
        self.prompts = [p.text for p in seen_prompts()]

    def __len__(self) -> int:
        return self.rows

    def sample(self, i: int) -> dict[str, Any]:
        """Sample `i`."""
        rng = np.random.default_rng([self.seed, i])
        frame = i % self.episode_length
        images = np.zeros((HISTORY_FRAMES, POLICY_FRAME, POLICY_FRAME, 3), dtype=np.uint8)
        cx, cy = rng.uniform(40, 184), rng.uniform(60, 164)
        vx, vy = rng.uniform(-4, 4, size=2)
        for j in range(HISTORY_FRAMES):
            if frame - (HISTORY_FRAMES - 1 - j) < 0:
                continue
            images[j, 28:196] = 90
            x = int(cx - vx * (HISTORY_FRAMES - 1 - j))
            y = int(cy - vy * (HISTORY_FRAMES - 1 - j))
            images[j, max(y - 8, 28) : min(y + 8, 196), max(x - 8, 0) : x + 8] = (200, 30, 30)
        pose = np.array([(cy - 112) / 10, (cx - 112) / 10, -2.0, (cx - 112) / 200], np.float32)
        ticks = np.arange(1, CHUNK_LEN + 1, dtype=np.float32)[:, None] / CHUNK_LEN
        actions = (ticks * pose[None, :] * 0.2).astype(np.float32)
        return {
            "images": images,
            "state": rng.normal(0, 1, STATE_DIM).astype(np.float32),
            "actions": actions,
            "plan": actions + np.float32(0.01),
            "target_pose": pose,
            "instruction": self.prompts[int(rng.integers(len(self.prompts)))],
        }

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Samples `indices` stacked."""
        items = [self.sample(int(i)) for i in np.asarray(indices).reshape(-1)]
        out: dict[str, Any] = {"instruction": [s["instruction"] for s in items]}
        for key in ("images", "state", "actions", "plan", "target_pose"):
            out[key] = np.stack([s[key] for s in items])
        return out

    def fingerprint(self) -> dict[str, Any]:
        """What identifies this dataset."""
        return {"kind": "synthetic", "rows": self.rows, "seed": self.seed}


class ConcatDataset:
    """Several datasets served as one, in order."""

    def __init__(self, parts: Sequence[TrainingDataset]) -> None:
        if not parts:
            raise InvalidParameterError("no datasets; train.datasets lists none")
        self.parts = list(parts)
        self.starts = np.cumsum([0] + [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.starts[-1])

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Samples `indices` (global) stacked, in the order asked."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        part = np.searchsorted(self.starts, idx, side="right") - 1
        pieces: list[tuple[np.ndarray, dict[str, Any]]] = []
        for k in np.unique(part):
            where = np.nonzero(part == k)[0]
            pieces.append((where, self.parts[int(k)].batch(idx[where] - self.starts[k])))
        keys = set.intersection(*(set(b) for _, b in pieces))
        out: dict[str, Any] = {}
        for key in keys:
            if key == "instruction":
                texts = [""] * len(idx)
                for where, b in pieces:
                    for w, text in zip(where, b[key], strict=True):
                        texts[int(w)] = text
                out[key] = texts
                continue
            first = np.asarray(pieces[0][1][key])
            arr = np.empty((len(idx), *first.shape[1:]), dtype=first.dtype)
            for where, b in pieces:
                arr[where] = b[key]
            out[key] = arr
        return out

    def fingerprint(self) -> dict[str, Any]:
        """The parts' fingerprints and one digest over them."""
        parts = [dataset_fingerprint(p) for p in self.parts]
        digest = hashlib.sha256(repr(parts).encode()).hexdigest()
        return {"sha256": digest, "rows": len(self), "parts": parts}


class Subset:
    """Rows ``start .. stop`` of a dataset (a training or a held-out part)."""

    def __init__(self, dataset: TrainingDataset, start: int, stop: int) -> None:
        if not 0 <= start < stop <= len(dataset):
            raise InvalidParameterError(
                f"rows {start}..{stop} of a dataset of {len(dataset)}; too few rows to split"
            )
        self.dataset, self.start, self.stop = dataset, start, stop

    def __len__(self) -> int:
        return self.stop - self.start

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Rows `indices` of the part."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"rows {idx.min()}..{idx.max()} of a part of {len(self)}")
        return self.dataset.batch(idx + self.start)


def split(dataset: TrainingDataset, val_fraction: float) -> tuple[TrainingDataset, Subset | None]:
    """The training rows and the held-out last `val_fraction` of them (None without)."""
    if val_fraction <= 0:
        return dataset, None
    cut = len(dataset) - max(1, int(round(val_fraction * len(dataset))))
    return Subset(dataset, 0, cut), Subset(dataset, cut, len(dataset))


def dataset_fingerprint(dataset: TrainingDataset) -> dict[str, Any]:
    """A dataset's own fingerprint, or one of its ``meta/`` files (a LeRobot folder)."""
    own = getattr(dataset, "fingerprint", None)
    if callable(own):
        result: dict[str, Any] = own()
        return result
    root = getattr(dataset, "root", None)
    out: dict[str, Any] = {"rows": len(dataset)}
    if root is not None:
        digest = hashlib.sha256()
        for name in ("info.json", "episodes.jsonl", "tasks.jsonl", "episodes_stats.jsonl"):
            f = Path(root) / "meta" / name
            if f.is_file():
                digest.update(name.encode() + f.read_bytes())
        out |= {"path": str(root), "sha256": digest.hexdigest()}
    return out


def open_datasets(paths: Sequence[Path]) -> ConcatDataset:
    """The collected folders of a config (LeRobot v2.1 or HDF5), served as one dataset.

    Each is read by :func:`uavtrack.data.open_dataset`; ``synthetic:ROWS`` stands for a
    :class:`SyntheticDataset` (tests and smoke runs).

    Raises:
        InvalidParameterError: a folder is missing.
        uavtrack.errors.DatasetReadError: a folder holds no dataset the readers can read.
    """
    from ..data import open_dataset

    parts: list[TrainingDataset] = []
    for p in paths:
        if p.name.startswith("synthetic:"):
            parts.append(SyntheticDataset(rows=int(p.name.split(":", 1)[1])))
            continue
        if not p.is_dir():
            raise InvalidParameterError(
                f"dataset {str(p)!r} is not a folder; collect one with "
                f"uavtrack collect --out {p} --frames 50000, or fix train.datasets"
            )
        parts.append(open_dataset(p))
    return ConcatDataset(parts)


def check_batch(batch: dict[str, Any], label: str, need_pose: bool) -> None:
    """Raises :class:`InvalidParameterError` for a batch that lacks what training reads."""
    need = [*REQUIRED_KEYS, label] + (["target_pose"] if need_pose else [])
    missing = [k for k in need if k not in batch and not (k == "images" and "features" in batch)]
    if missing:
        raise InvalidParameterError(
            f"the dataset's samples lack {', '.join(missing)}; training reads "
            f"{', '.join(dict.fromkeys(need))}"
        )
    actions = np.asarray(batch[label])
    if actions.shape[1:] != (CHUNK_LEN, ACTION_DIM):
        raise InvalidParameterError(
            f"{label} of shape {list(actions.shape)}; expected [B, {CHUNK_LEN}, {ACTION_DIM}]"
        )
