"""A training reader of collected HDF5 datasets (``uavtrack collect --format hdf5``).

:class:`Hdf5Reader` serves the same samples as :class:`~uavtrack.data.LeRobotReader`
(:class:`~uavtrack.data.samples.SampleReader`) from ``DIR/hdf5/episode_N.hdf5``: every
column of every episode is read once at open; the frames are read per sample from
``Observations/Images/cam_high`` (lossless, gzip one frame a chunk), the episode files kept
open in a small LRU. The files' own history datasets (``frame(i-1..3)``, virtual datasets onto
``cam_high`` with fill 0) hold the same 4-frame history; a test checks they agree.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..errors import DatasetReadError
from . import hdf5 as h5
from .samples import SampleReader

OPEN_FILES = 16
# Sample key -> HDF5 dataset, dtype, shape of one row.
DATASETS: dict[str, tuple[str, str, tuple[int, ...]]] = {
    "state": ("State", "float32", (4,)),
    "target_pose": ("TargetPose", "float32", (4,)),
    "target_box": ("TargetBox", "float32", (4,)),
    "uav_pose": ("UAVPose", "float32", (4,)),
    "actions": ("Action", "float32", (25, 4)),
    "plan": ("ActionPlan", "float32", (25, 4)),
    "tracked": ("Tracked", "bool", ()),
}
# Datasets that files written before them lack (all of a collection's files, or none).
OPTIONAL = frozenset({"target_box"})
CAMERA = "Observations/Images/cam_high"


class _Hdf5Frames:
    """The frames of the episode files, read per call from ``cam_high``."""

    def __init__(self, paths: list[Path]) -> None:
        self.paths = paths
        self._open: OrderedDict[int, Any] = OrderedDict()

    def __getstate__(self) -> dict[str, Any]:
        return {"paths": self.paths, "_open": OrderedDict()}

    def _file(self, k: int) -> Any:
        f = self._open.get(k)
        if f is None:
            try:
                f = h5py.File(self.paths[k], "r")
            except OSError as e:
                raise DatasetReadError(f"{self.paths[k]}: cannot open the HDF5 file ({e})") from e
            self._open[k] = f
            while len(self._open) > OPEN_FILES:
                self._open.popitem(last=False)[1].close()
        else:
            self._open.move_to_end(k)
        return f

    def window(self, k: int, lo: int, hi: int) -> np.ndarray:
        return np.asarray(self._file(k)[CAMERA][lo : hi + 1])

    def episode(self, k: int) -> np.ndarray:
        return np.asarray(self._file(k)[CAMERA][()])

    def close(self) -> None:
        for f in self._open.values():
            f.close()
        self._open.clear()


class Hdf5Reader(SampleReader):
    """Random access to an HDF5 collection's rows as training samples.

    The samples and methods are :class:`~uavtrack.data.samples.SampleReader`'s (as
    :class:`~uavtrack.data.LeRobotReader`); ``instruction`` is the file's ``Prompts`` row, the
    task indices number the instructions in order of first appearance (as LeRobot's
    ``tasks.jsonl``), ``index`` is the global row and ``timestamp`` is ``frame_index / fps``.
    The frames are the recorded frames exactly (the files are lossless).

    Args:
        root: The collection folder (the one holding ``hdf5/``).

    Raises:
        DatasetReadError: no ``hdf5/episode_0.hdf5``, a file of another schema, or a dataset
            of the wrong shape (the message names the file).
    """

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetReadError(f"{self.root} is not a folder; expected an HDF5 collection")
        # As the writer: the episodes 0 .. k-1 whose files all exist are the dataset.
        paths: list[Path] = []
        while h5.episode_path(self.root, len(paths)).is_file():
            paths.append(h5.episode_path(self.root, len(paths)))
        if not paths:
            raise DatasetReadError(
                f"{self.root} is not an HDF5 collection: {h5.episode_path(self.root, 0)} is "
                "missing (collect one with uavtrack collect --format hdf5)"
            )
        parts: dict[str, list[np.ndarray]] = {k: [] for k in DATASETS}
        prompts: list[str] = []
        self.lengths = []
        self.fps = h5.FPS
        shape: tuple[int, ...] = ()
        for path in paths:
            try:
                with h5py.File(path, "r") as f:
                    schema = f.attrs.get("schema")
                    schema = schema.decode() if isinstance(schema, bytes) else schema
                    if schema != h5.SCHEMA:
                        raise DatasetReadError(
                            f"{path}: schema {schema!r}; this reader reads {h5.SCHEMA!r}"
                        )
                    self.fps = int(f.attrs["fps"])
                    cam = f[CAMERA]
                    n = int(cam.shape[0])
                    shape = tuple(cam.shape[1:])
                    for key, (name, dtype, row) in DATASETS.items():
                        if key in OPTIONAL and name not in f:
                            continue
                        d = f[name]
                        if tuple(d.shape) != (n, *row):
                            raise DatasetReadError(
                                f"{path}: {name} of shape {d.shape}, expected {(n, *row)}"
                            )
                        parts[key].append(np.asarray(d[()]).astype(dtype, copy=False))
                    p = f["Prompts"].asstr()[()] if n else []
                    prompts.extend(str(x) for x in p)
            except KeyError as e:
                raise DatasetReadError(f"{path}: no {e} (not an uavtrack HDF5 episode)") from e
            self.lengths.append(n)
        if len(shape) != 3 or shape[2] != 3:
            raise DatasetReadError(f"{paths[0]}: {CAMERA} of frame shape {shape}")
        self.frame_shape = (int(shape[0]), int(shape[1]), 3)
        for key in OPTIONAL:
            if 0 < len(parts[key]) < len(paths):
                raise DatasetReadError(
                    f"{self.root}: {DATASETS[key][0]} is in {len(parts[key])} of the "
                    f"{len(paths)} episode files; a collection's files have it all or none"
                )
        cols = {k: np.concatenate(v) for k, v in parts.items() if v}
        self.tasks = list(dict.fromkeys(prompts))
        index_of = {t: i for i, t in enumerate(self.tasks)}
        frame_index = np.concatenate([np.arange(n, dtype=np.int64) for n in self.lengths])
        cols["timestamp"] = (frame_index / self.fps).astype(np.float32)
        cols["frame_index"] = frame_index
        cols["episode_index"] = np.repeat(np.arange(len(paths), dtype=np.int64), self.lengths)
        cols["index"] = np.arange(len(frame_index), dtype=np.int64)
        cols["task_index"] = np.array([index_of[p] for p in prompts], dtype=np.int64)
        self.columns = cols
        self.frames: _Hdf5Frames = _Hdf5Frames(paths)
        self._setup()

    def __repr__(self) -> str:
        return (
            f"Hdf5Reader({str(self.root)!r}: {self.num_episodes} episodes, {len(self)} rows, "
            f"{len(self.tasks)} tasks)"
        )
