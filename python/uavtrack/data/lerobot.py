"""The LeRobot v2.1 writer: parquet per episode, an H.264 MP4 per episode, JSON metadata.

Layout (LeRobot ``CODEBASE_VERSION = "v2.1"``, read by lerobot 0.3.3)::

    meta/info.json                 codebase_version, fps, features, counts, path templates
    meta/tasks.jsonl               {"task_index", "task"}: the instructions
    meta/episodes.jsonl            {"episode_index", "tasks", "length"} + our per-episode facts
    meta/episodes_stats.jsonl      {"episode_index", "stats"}: min/max/mean/std/count per feature
    data/chunk-000/episode_000000.parquet
    videos/chunk-000/observation.images.cam_high/episode_000000.mp4

Commit order and crash safety. An episode's MP4 and parquet are written under ``.tmp/`` and
renamed into place; then its lines are appended to ``tasks.jsonl`` (new instructions only),
``episodes_stats.jsonl`` and ``episodes.jsonl``, each as one complete line; last,
``info.json`` is rewritten atomically with the new counts. ``info.json`` is the commit mark:
its ``total_episodes`` episodes are the dataset. A kill can leave at most one episode past
the mark (its files, some of its lines, all complete); :meth:`LeRobotWriter.open` (what
``--resume`` calls) cuts it, so that the files and lines equal those of the mark. The JSON
lines are appended rather than rewritten because ``episodes_stats.jsonl`` grows by about
20 KB per episode: rewriting it whole after every episode would write tens of gigabytes over
a paper-sized collection.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..benchmark.protocol import CHUNK_LEN, POLICY_FRAME
from ..benchmark.runs import dumps, write_json
from ..errors import DamagedRunError
from .episode import RecordedEpisode, remove_uncommitted, tmp_dir
from .stats import episode_stats, image_stats, serialize
from .video import encode_mp4, video_info

CODEBASE_VERSION = "v2.1"
FPS = 5
CHUNKS_SIZE = 1000
CAMERA_KEY = "observation.images.cam_high"
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
INFO_PATH = "meta/info.json"
TASKS_PATH = "meta/tasks.jsonl"
EPISODES_PATH = "meta/episodes.jsonl"
EPISODES_STATS_PATH = "meta/episodes_stats.jsonl"
ROBOT_TYPE = "uavtrack_uav"

_AXES = ["dx", "dy", "dz", "dyaw"]


def features() -> dict[str, dict[str, Any]]:
    """The dataset's features as ``meta/info.json`` lists them (dtype, shape, names)."""
    s = POLICY_FRAME
    return {
        CAMERA_KEY: {
            "dtype": "video",
            "shape": [s, s, 3],
            "names": ["height", "width", "channels"],
            "info": video_info(FPS, s, s),
        },
        "observation.state": {
            "dtype": "float32",
            "shape": [4],
            "names": ["vx", "vy", "vz", "yaw_rate"],
        },
        "observation.target_pose": {"dtype": "float32", "shape": [4], "names": list(_AXES)},
        "observation.target_box": {
            "dtype": "float32",
            "shape": [4],
            "names": ["x0", "y0", "x1", "y1"],
        },
        "observation.uav_pose": {"dtype": "float32", "shape": [4], "names": ["x", "y", "z", "yaw"]},
        "action": {"dtype": "float32", "shape": [CHUNK_LEN, 4], "names": ["tick", "axis"]},
        "action.plan": {"dtype": "float32", "shape": [CHUNK_LEN, 4], "names": ["tick", "axis"]},
        "tracked": {"dtype": "bool", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def _hf_feature(ft: dict[str, Any]) -> dict[str, Any]:
    """A feature as ``datasets.Features`` serialises it (as get_hf_features_from_features)."""
    shape = list(ft["shape"])
    if shape == [1]:
        return {"dtype": ft["dtype"], "_type": "Value"}
    if len(shape) == 1:
        return {
            "feature": {"dtype": ft["dtype"], "_type": "Value"},
            "length": shape[0],
            "_type": "Sequence",
        }
    return {"shape": shape, "dtype": ft["dtype"], "_type": f"Array{len(shape)}D"}


def _arrow_type(ft: dict[str, Any]) -> pa.DataType:
    """The parquet (storage) type of a feature: ``Array2D`` is stored as nested lists."""
    base = {"float32": pa.float32(), "int64": pa.int64(), "bool": pa.bool_()}[ft["dtype"]]
    shape = list(ft["shape"])
    if shape == [1]:
        return base
    if len(shape) == 1:
        return pa.list_(base, shape[0])
    t = base
    for _ in shape:
        t = pa.list_(t)
    return t


def table_features() -> dict[str, dict[str, Any]]:
    """The features stored in the parquet files (all but the video), in column order."""
    return {k: v for k, v in features().items() if v["dtype"] != "video"}


def arrow_schema() -> pa.Schema:
    """The parquet schema, with the Hugging Face features in its ``huggingface`` metadata."""
    fts = table_features()
    hf = {"info": {"features": {k: _hf_feature(v) for k, v in fts.items()}}}
    return pa.schema(
        [pa.field(k, _arrow_type(v), metadata=_extension(v)) for k, v in fts.items()],
        metadata={"huggingface": json.dumps(hf)},
    )


def _extension(ft: dict[str, Any]) -> dict[str, str] | None:
    """The Arrow extension-type field metadata that ``datasets`` writes for ``ArrayND``.

    Written with the nested-list storage, it is exactly what Arrow stores for the extension
    type, so that ``datasets`` reads the column back as ``Array2D`` (it keeps the
    ``huggingface`` features only where the stored type matches them); readers without
    ``datasets`` see the plain nested lists.
    """
    shape = list(ft["shape"])
    if len(shape) < 2:
        return None
    return {
        "ARROW:extension:name": f"datasets.features.features.Array{len(shape)}DExtensionType",
        "ARROW:extension:metadata": json.dumps([shape, ft["dtype"]]),
    }


def _nested(values: np.ndarray) -> pa.Array:
    """A float32 [T, A, B] array as list<list<float32>> (the storage of ``Array2D``)."""
    t, a, b = values.shape
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    inner = pa.ListArray.from_arrays(pa.array(np.arange(0, t * a * b + 1, b, dtype=np.int32)), flat)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, t * a + 1, a, dtype=np.int32)), inner)


def _fixed(values: np.ndarray) -> pa.Array:
    t, n = values.shape
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, n)


def episode_columns(ep: RecordedEpisode, task_index: int) -> dict[str, np.ndarray]:
    """The parquet columns of an episode as numpy arrays (also what the statistics read)."""
    n = ep.length
    frame_index = np.arange(n, dtype=np.int64)
    return {
        "observation.state": ep.state,
        "observation.target_pose": ep.target_pose,
        "observation.target_box": ep.target_box,
        "observation.uav_pose": ep.uav_pose,
        "action": ep.action,
        "action.plan": ep.plan,
        "tracked": ep.tracked.astype(bool),
        # LeRobot's timestamp = frame_index / fps, stored as float32.
        "timestamp": (frame_index / FPS).astype(np.float32),
        "frame_index": frame_index,
        "episode_index": np.full(n, ep.episode_index, dtype=np.int64),
        "index": ep.frame_offset + frame_index,
        "task_index": np.full(n, task_index, dtype=np.int64),
    }


def episode_table(columns: dict[str, np.ndarray]) -> pa.Table:
    """The parquet table of an episode's columns."""
    schema = arrow_schema()
    arrays = []
    for f in schema:
        v = columns[f.name]
        if v.ndim == 3:
            arrays.append(_nested(v))
        elif v.ndim == 2:
            arrays.append(_fixed(v))
        else:
            arrays.append(pa.array(v, type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def data_path(episode_index: int) -> str:
    """An episode's parquet file, relative to the dataset root."""
    return DATA_PATH.format(episode_chunk=episode_index // CHUNKS_SIZE, episode_index=episode_index)


def video_path(episode_index: int, key: str = CAMERA_KEY) -> str:
    """An episode's video file, relative to the dataset root."""
    return VIDEO_PATH.format(
        episode_chunk=episode_index // CHUNKS_SIZE, video_key=key, episode_index=episode_index
    )


def staged_video_path(root: Path, episode_index: int) -> Path:
    """Where an episode's MP4 is written before its commit moves it to :func:`video_path`."""
    return tmp_dir(root) / f"episode_{episode_index:06d}.mp4"


def stage_video(root: Path, episode_index: int, frames: np.ndarray) -> dict[str, np.ndarray]:
    """Encodes an episode's camera to its staged MP4; returns the frames' statistics.

    The statistics are taken from the frames before encoding, as lerobot takes them.
    """
    path = staged_video_path(root, episode_index)
    path.parent.mkdir(exist_ok=True)
    encode_mp4(frames, path, FPS)
    return image_stats(frames)


def empty_info() -> dict[str, Any]:
    """``meta/info.json`` of a dataset without episodes."""
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": 0,
        "total_frames": 0,
        "total_tasks": 0,
        "total_videos": 0,
        "total_chunks": 0,
        "chunks_size": CHUNKS_SIZE,
        "fps": FPS,
        "splits": {},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": features(),
    }


@dataclass
class StagedLeRobot:
    """An episode written under ``.tmp/``, with its metadata lines ready."""

    episode_index: int
    length: int
    task_index: int
    task: str
    moves: list[tuple[Path, Path]]
    episode_line: dict[str, Any]
    stats_line: dict[str, Any]


def _read_lines(path: Path) -> list[str]:
    """The complete lines of a JSON-lines file (a final line without newline is dropped)."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    return [ln for ln in lines[:-1] if ln.strip()]


def _rewrite_lines(path: Path, lines: list[str]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("".join(ln + "\n" for ln in lines), encoding="utf-8")
    os.replace(tmp, path)


def _append_line(path: Path, value: Any) -> None:
    """Appends one complete JSON line in a single write."""
    data = (dumps(value) + "\n").encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        written = os.write(fd, data)
        if written != len(data):
            raise OSError(28, "short write (no space left on device?)", str(path))
    finally:
        os.close(fd)


class LeRobotWriter:
    """Writes collected episodes as a LeRobot v2.1 dataset (see the module docstring)."""

    name = "lerobot"

    def __init__(self) -> None:
        self.root = Path()
        self.info: dict[str, Any] = empty_info()
        self.tasks: list[str] = []  # committed, in task_index order
        self.task_index: dict[str, int] = {}  # committed and staged
        self.pending_tasks: list[str] = []  # staged tasks beyond the committed ones, in order

    def committed(self, root: Path) -> int:
        """``total_episodes`` of ``meta/info.json`` (0 without it)."""
        path = root / INFO_PATH
        if not path.exists():
            return 0
        try:
            return int(json.loads(path.read_text())["total_episodes"])
        except (ValueError, KeyError, TypeError) as e:
            raise DamagedRunError(
                str(path), None, f"not a LeRobot info.json ({e})", "collect again with --overwrite"
            ) from e

    def open(self, root: Path, committed: int) -> list[dict[str, Any]]:
        """Prepares `root`; cuts everything past episode `committed` (left by a kill)."""
        self.root = root
        (root / "meta").mkdir(parents=True, exist_ok=True)
        info_path = root / INFO_PATH
        old = json.loads(info_path.read_text()) if info_path.exists() else empty_info()
        episodes = [json.loads(ln) for ln in _read_lines(root / EPISODES_PATH)][:committed]
        stats = _read_lines(root / EPISODES_STATS_PATH)[:committed]
        if len(episodes) < committed or len(stats) < committed:
            raise DamagedRunError(
                str(root / "meta"),
                None,
                f"the metadata holds fewer than the {committed} committed episodes",
                "collect again with --overwrite",
            )
        all_tasks = [json.loads(ln)["task"] for ln in _read_lines(root / TASKS_PATH)]
        used = {t for e in episodes for t in e["tasks"]}
        # Tasks are numbered in order of first appearance: the committed episodes use a prefix.
        n_tasks = max((all_tasks.index(t) + 1 for t in used), default=0)
        self.tasks = all_tasks[:n_tasks]
        self.task_index = {t: i for i, t in enumerate(self.tasks)}
        self.pending_tasks = []
        _rewrite_lines(root / EPISODES_PATH, [dumps(e) for e in episodes])
        _rewrite_lines(root / EPISODES_STATS_PATH, stats)
        _rewrite_lines(
            root / TASKS_PATH,
            [dumps({"task_index": i, "task": t}) for i, t in enumerate(self.tasks)],
        )
        for sub in ("data", "videos"):
            if (root / sub).exists():
                remove_uncommitted(sorted((root / sub).rglob("episode_*")), committed)
        self.info = empty_info()
        self.info["features"] = old.get("features", self.info["features"])
        frames = sum(int(e["length"]) for e in episodes)
        self._set_counts(committed, frames)
        write_json(info_path, self.info)
        return episodes

    def _set_counts(self, episodes: int, frames: int) -> None:
        self.info["total_episodes"] = episodes
        self.info["total_frames"] = frames
        self.info["total_tasks"] = len(self.tasks)
        self.info["total_videos"] = episodes
        self.info["total_chunks"] = -(-episodes // CHUNKS_SIZE)
        self.info["splits"] = {"train": f"0:{episodes}"} if episodes else {}

    def stage(self, episode: RecordedEpisode) -> Callable[[], StagedLeRobot]:
        """Numbers the episode's task; returns the job that encodes and writes its files."""
        task = episode.instruction
        if task not in self.task_index:
            self.task_index[task] = len(self.task_index)
            self.pending_tasks.append(task)
        task_index = self.task_index[task]
        root = self.root

        def job() -> StagedLeRobot:
            k = episode.episode_index
            tmp = tmp_dir(root)
            tmp.mkdir(exist_ok=True)
            media = episode.media
            video_tmp = staged_video_path(root, k)
            data_tmp = tmp / f"episode_{k:06d}.parquet"
            staged = StagedLeRobot(
                k,
                episode.length,
                task_index,
                task,
                [(video_tmp, root / video_path(k)), (data_tmp, root / data_path(k))],
                {},
                {},
            )
            try:
                if media is not None and media.video is not None and media.image_stats:
                    camera_stats = media.image_stats  # encoded where it was recorded
                else:
                    camera_stats = stage_video(root, k, episode.camera())
                columns = episode_columns(episode, task_index)
                pq.write_table(episode_table(columns), data_tmp)
                stats = episode_stats(columns, {}) | {CAMERA_KEY: camera_stats}
            except BaseException:
                self.discard(staged)
                raise
            staged.stats_line = {"episode_index": k, "stats": serialize(stats)}
            staged.episode_line = {
                "episode_index": k,
                "tasks": [task],
                "length": episode.length,
                **episode.summary(),
            }
            return staged

        return job

    def commit(self, staged: StagedLeRobot) -> None:
        """Renames the episode's files into place, appends its lines, rewrites info.json."""
        if staged.episode_index != self.info["total_episodes"]:
            raise RuntimeError(
                f"episode {staged.episode_index} committed after {self.info['total_episodes']}"
            )
        lines = [self.root / p for p in (TASKS_PATH, EPISODES_STATS_PATH, EPISODES_PATH)]
        sizes = [p.stat().st_size if p.exists() else 0 for p in lines]
        n_tasks = len(self.tasks)
        new_tasks = self.pending_tasks[: max(0, staged.task_index + 1 - n_tasks)]
        moved: list[Path] = []
        try:
            for src, dst in staged.moves:
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(src, dst)
                moved.append(dst)
            for i, task in enumerate(new_tasks):
                _append_line(lines[0], {"task_index": n_tasks + i, "task": task})
            _append_line(lines[1], staged.stats_line)
            _append_line(lines[2], staged.episode_line)
            before = dict(self.info)
            self.tasks.extend(new_tasks)
            self._set_counts(staged.episode_index + 1, self.info["total_frames"] + staged.length)
            try:
                write_json(self.root / INFO_PATH, self.info)
            except BaseException:
                self.info = before
                del self.tasks[n_tasks:]
                raise
        except BaseException:
            # Undo the episode: its files and lines go, the commit mark is unchanged.
            for dst in moved:
                dst.unlink(missing_ok=True)
            for p, size in zip(lines, sizes, strict=True):
                if p.exists():
                    os.truncate(p, size)
            raise
        del self.pending_tasks[: len(new_tasks)]

    def discard(self, staged: StagedLeRobot) -> None:
        """Removes the staged files (temporary ones; never a committed file)."""
        for src, _dst in staged.moves:
            src.unlink(missing_ok=True)

    def close(self) -> None:
        """Removes the temporary folder."""
        shutil.rmtree(tmp_dir(self.root), ignore_errors=True)
