"""A training reader of collected LeRobot v2.1 datasets, without torch or lerobot.

:class:`LeRobotReader` opens a folder written by ``uavtrack collect`` (or any LeRobot v2.1
dataset with the same features) with numpy, pyarrow and PyAV, and serves random samples as
the harness feeds a policy::

    from uavtrack.data import LeRobotReader

    ds = LeRobotReader("data/small")
    item = ds[123]              # one row: a dict of numpy arrays
    batch = ds.sample(32, rng)  # the same, stacked

A sample of row `t` of an episode holds ``images`` uint8 [4, 224, 224, 3], frames t-3 .. t,
oldest first, **black (zeros) where t-3+j < 0**, exactly as the harness's history starts an
episode (``feed.rs``); ``image_is_pad`` bool [4] flags those. LeRobot instead repeats the
episode's first frame there and flags it ``..._is_pad``: the unpadded frames are the same
pixels (``make verify-lerobot`` checks it). The table columns of every episode are read once
into numpy at open (a few hundred bytes a row: 0.9 KB with both chunks); the frames come from
:class:`~uavtrack.data.frames.FrameSource` (whole episodes decoded once and cached when they
fit ``cache_bytes``, else a seek to the keyframe before the history per sample).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..benchmark.protocol import CHUNK_LEN
from ..errors import DatasetReadError
from . import lerobot as lr
from .frames import FrameSource, Mode
from .samples import SampleReader

# Sample key -> (parquet column, dtype, shape of one row).
COLUMNS: dict[str, tuple[str, str, tuple[int, ...]]] = {
    "state": ("observation.state", "float32", (4,)),
    "target_pose": ("observation.target_pose", "float32", (4,)),
    "target_box": ("observation.target_box", "float32", (4,)),
    "uav_pose": ("observation.uav_pose", "float32", (4,)),
    "actions": ("action", "float32", (CHUNK_LEN, 4)),
    "plan": ("action.plan", "float32", (CHUNK_LEN, 4)),
    "tracked": ("tracked", "bool", ()),
    "timestamp": ("timestamp", "float32", ()),
    "frame_index": ("frame_index", "int64", ()),
    "episode_index": ("episode_index", "int64", ()),
    "index": ("index", "int64", ()),
    "task_index": ("task_index", "int64", ()),
}
# Columns a dataset may lack (another LeRobot dataset, or one written before the plan or the
# target's box).
OPTIONAL: frozenset[str] = frozenset({"plan", "uav_pose", "tracked", "target_pose", "target_box"})


def _jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise DatasetReadError(f"{path} is missing; a LeRobot v2.1 dataset has it")
    out = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except ValueError as e:
            raise DatasetReadError(f"{path}, line {n}: not JSON ({e})") from e
    return out


def _to_numpy(col: pa.ChunkedArray, dtype: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A column as one numpy array [rows, *shape] (fixed-size or nested lists flattened)."""
    arr: Any = col.combine_chunks() if col.num_chunks != 1 else col.chunk(0)
    if isinstance(arr, pa.ExtensionArray):
        # Where `datasets` is imported (lerobot's environment), it registers its ArrayND
        # extension types and pyarrow reads the Array2D columns as those: use their storage.
        arr = arr.storage
    rows = len(arr)
    for n in shape:
        if not (pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type)):
            raise DatasetReadError(f"{where}: type {col.type}, expected rows of shape {shape}")
        if pa.types.is_list(arr.type):
            lengths = np.diff(arr.offsets.to_numpy(zero_copy_only=False))
            if arr.null_count or not (lengths == n).all():
                raise DatasetReadError(f"{where}: rows not all of shape {shape}")
        arr = arr.flatten()
    if pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type):
        raise DatasetReadError(f"{where}: type {col.type}, expected rows of shape {shape}")
    if arr.null_count:
        raise DatasetReadError(f"{where}: null values")
    values = arr.to_numpy(zero_copy_only=False)
    if values.size != rows * int(np.prod(shape)):
        raise DatasetReadError(f"{where}: {values.size} values, expected {rows} x {shape}")
    return values.astype(dtype, copy=False).reshape((rows, *shape))


class LeRobotReader(SampleReader):
    """Random access to a LeRobot v2.1 dataset's rows as training samples.

    ``len(reader)`` is the number of rows (frames) of the dataset; ``reader[i]`` is global
    row `i` (LeRobot's ``index``). Everything but the frames is in memory after open.

    Args:
        root: The dataset folder (the one holding ``meta/info.json``).
        video_mode: ``auto`` (cache whole decoded episodes when the whole dataset fits
            `cache_bytes`, else seek per sample), ``episode`` or ``window``; see
            :mod:`uavtrack.data.frames`.
        cache_bytes: The budget of decoded frames in ``episode`` mode (default 1 GiB, about
            7,000 frames).
        camera: The video feature served as ``images`` (default: the collection's camera).

    Raises:
        DatasetReadError: `root` is not a LeRobot v2.1 dataset, or a file is missing or
            disagrees with ``meta/info.json`` (the message names the file).
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        *,
        video_mode: Mode = "auto",
        cache_bytes: int = 2**30,
        camera: str = lr.CAMERA_KEY,
    ) -> None:
        self.root = Path(root)
        self.info = self._read_info(camera)
        self.fps = int(self.info["fps"])
        self.camera = camera
        cam = self.info["features"][camera]
        h, w, c = (int(x) for x in cam["shape"])
        self.frame_shape = (h, w, c)
        self.tasks = self._read_tasks()
        self.episodes = _jsonl(self.root / lr.EPISODES_PATH)
        n_ep = int(self.info["total_episodes"])
        if len(self.episodes) < n_ep:
            raise DatasetReadError(
                f"{self.root / lr.EPISODES_PATH}: {len(self.episodes)} episodes, "
                f"meta/info.json says total_episodes {n_ep}"
            )
        # Lines past the commit mark (info.json) are an unfinished episode: not the dataset.
        self.episodes = self.episodes[:n_ep]
        for k, e in enumerate(self.episodes):
            if e.get("episode_index") != k:
                raise DatasetReadError(
                    f"{self.root / lr.EPISODES_PATH}: line {k + 1} is episode "
                    f"{e.get('episode_index')}, expected {k}"
                )
        self.lengths = [int(e["length"]) for e in self.episodes]
        self.columns = self._read_columns()
        n = len(self.columns["index"])
        if n != int(self.info["total_frames"]):
            raise DatasetReadError(
                f"{self.root}: the parquet files hold {n} rows, meta/info.json says "
                f"total_frames {self.info['total_frames']}"
            )
        paths = [self._file("video_path", k, camera) for k in range(n_ep)]
        self.frames: FrameSource = FrameSource(
            paths, self.lengths, self.fps, self.frame_shape, video_mode, cache_bytes
        )
        self._setup()

    # ---- opening -------------------------------------------------------------------------

    def _read_info(self, camera: str) -> dict[str, Any]:
        path = self.root / lr.INFO_PATH
        if not self.root.is_dir():
            raise DatasetReadError(f"{self.root} is not a folder; expected a LeRobot dataset")
        if not path.is_file():
            raise DatasetReadError(
                f"{self.root} is not a LeRobot dataset: {path} is missing (collect one with "
                "uavtrack collect --out DIR)"
            )
        try:
            info: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        except ValueError as e:
            raise DatasetReadError(f"{path}: not JSON ({e})") from e
        version = info.get("codebase_version")
        if version != lr.CODEBASE_VERSION:
            raise DatasetReadError(
                f"{path}: codebase_version {version!r}; this reader reads LeRobot "
                f"{lr.CODEBASE_VERSION!r} datasets"
            )
        missing = [
            k
            for k in ("fps", "features", "total_episodes", "total_frames", "data_path")
            if k not in info
        ]
        if missing:
            raise DatasetReadError(f"{path}: no {', '.join(missing)}")
        fts = info["features"]
        if camera not in fts or fts[camera].get("dtype") != "video" or "video_path" not in info:
            raise DatasetReadError(
                f"{path}: no video feature {camera!r} (features: {', '.join(fts)})"
            )
        need = [c for key, (c, _, _) in COLUMNS.items() if key not in OPTIONAL and c not in fts]
        if need:
            raise DatasetReadError(f"{path}: features {', '.join(need)} missing")
        return info

    def _read_tasks(self) -> list[str]:
        path = self.root / lr.TASKS_PATH
        lines = _jsonl(path)
        tasks = {int(t["task_index"]): str(t["task"]) for t in lines}
        if sorted(tasks) != list(range(len(tasks))):
            raise DatasetReadError(f"{path}: task_index not 0 .. {len(tasks) - 1}")
        return [tasks[i] for i in range(len(tasks))]

    def _file(self, template: str, k: int, key: str = "") -> Path:
        chunk = k // int(self.info.get("chunks_size", lr.CHUNKS_SIZE))
        rel = self.info[template].format(episode_chunk=chunk, episode_index=k, video_key=key)
        path = self.root / rel
        if not path.is_file():
            raise DatasetReadError(f"{path} is missing (episode {k} of meta/episodes.jsonl)")
        return Path(path)

    def _read_columns(self) -> dict[str, np.ndarray]:
        fts = self.info["features"]
        keys = [k for k, (c, _, _) in COLUMNS.items() if c in fts]
        parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        for k, length in enumerate(self.lengths):
            path = self._file("data_path", k)
            try:
                table = pq.read_table(path, columns=[COLUMNS[key][0] for key in keys])
            except (pa.ArrowException, OSError) as e:
                raise DatasetReadError(f"{path}: cannot read the parquet file ({e})") from e
            if table.num_rows != length:
                raise DatasetReadError(
                    f"{path}: {table.num_rows} rows, meta/episodes.jsonl says length {length}"
                )
            for key in keys:
                name, dtype, shape = COLUMNS[key]
                parts[key].append(_to_numpy(table[name], dtype, shape, f"{path}, column {name}"))
            ep, fi = parts["episode_index"][-1], parts["frame_index"][-1]
            if not (ep == k).all() or not (fi == np.arange(length)).all():
                raise DatasetReadError(
                    f"{path}: episode_index / frame_index are not episode {k}'s rows 0 .. "
                    f"{length - 1}"
                )
            ts = parts["timestamp"][-1]
            if not np.allclose(ts, fi / self.fps, rtol=0, atol=1e-4):
                raise DatasetReadError(f"{path}: timestamp is not frame_index / {self.fps}")
        cols = {
            k: (np.concatenate(v) if v else np.empty((0, *COLUMNS[k][2]), COLUMNS[k][1]))
            for k, v in parts.items()
        }
        if (
            len(self.tasks)
            and len(cols["task_index"])
            and cols["task_index"].max() >= len(self.tasks)
        ):
            raise DatasetReadError(
                f"{self.root}: a task_index beyond meta/tasks.jsonl's {len(self.tasks)} tasks"
            )
        return cols

    def __repr__(self) -> str:
        return (
            f"LeRobotReader({str(self.root)!r}: {self.num_episodes} episodes, {len(self)} rows, "
            f"{len(self.tasks)} tasks, video {self.frames.mode})"
        )


def open_dataset(
    root: str | os.PathLike[str], format: str | None = None, **kwargs: Any
) -> SampleReader:
    """Opens a collected dataset for training, LeRobot v2.1 or HDF5.

    Args:
        root: The collection folder.
        format: ``"lerobot"`` or ``"hdf5"``; by default LeRobot where ``meta/info.json``
            exists, else HDF5 where ``hdf5/`` does (a collection of both formats opens as
            LeRobot).
        **kwargs: Passed to :class:`LeRobotReader` (``video_mode``, ``cache_bytes``, ...).

    Raises:
        DatasetReadError: `root` holds neither format, or the chosen one cannot be read.
        ValueError: an unknown `format`.
    """
    from .hdf5_reader import Hdf5Reader

    path = Path(root)
    if format is None:
        format = "hdf5" if not (path / lr.INFO_PATH).exists() and (path / "hdf5").is_dir() else ""
        format = format or "lerobot"
    if format == "lerobot":
        return LeRobotReader(path, **kwargs)
    if format == "hdf5":
        return Hdf5Reader(path)
    raise ValueError(f"format {format!r}; expected 'lerobot' or 'hdf5'")
