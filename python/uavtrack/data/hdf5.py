"""The HDF5 writer: one ``episode_N.hdf5`` per trajectory, the paper's layout (docs/DATASETS.md).

Schema (``uavtrack-hdf5/1``), file ``DIR/hdf5/episode_N.hdf5`` for collection episode ``N``,
``T`` rows (one per 5 Hz observation, as in the LeRobot writer)::

    Observations/Images/cam_high     uint8 [T, 224, 224, 3]  the current policy frame
    Observations/Images/frame(i-1)   uint8 [T, 224, 224, 3]  frame t-1 (black before it exists)
    Observations/Images/frame(i-2)   uint8 [T, 224, 224, 3]  frame t-2
    Observations/Images/frame(i-3)   uint8 [T, 224, 224, 3]  frame t-3
    State                            float32 [T, 4]          S_t (vx, vy, vz m/s, yaw rate rad/s)
    Prompts                          str [T]                 the instruction, per row
    Action                           float32 [T, 25, 4]      the executed chunk (next 25 ticks)
    ActionPlan                       float32 [T, 25, 4]      the expert's continuous plan
    TargetPose                       float32 [T, 4]          P_t (target in the UAV body frame)
    TargetBox                        float32 [T, 4]          the target's box in cam_high (x0, y0,
                                                             x1, y1 px; zeros when not in view)
    UAVPose                          float32 [T, 4]          the UAV's absolute pose
    Tracked                          bool [T]                observation t tracked
    attributes                       schema, fps, episode_index, key, source, town, target_type,
                                     distance, instruction, success, termination, steps,
                                     tracked_steps, collision, spec (JSON)

With ``uavtrack collect --native``, also the paper's resolution, the same views rendered at
the camera's native size::

    Observations/ImagesNative/cam_high     uint8 [T, 600, 800, 3]
    Observations/ImagesNative/frame(i-k)   uint8 [T, 600, 800, 3]  k = 1, 2, 3, as above

``cam_high`` is chunked one frame a chunk and gzip-compressed (level 1). The history frames
are HDF5 virtual datasets onto ``cam_high`` shifted by 1-3 rows, with fill value 0 before the
episode's start: exactly the 4-frame history the harness feeds (black before t = 3) at no
extra size. The paper stores only the native 600x800 frames; these files store the 224x224
policy frames the model sees, and the native ones on request (about 10x the size).

Each file is written under ``DIR/.tmp/`` and renamed into place: the file is its own commit
mark, and the episodes ``0 .. k-1`` whose files all exist are committed.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .episode import RecordedEpisode, remove_uncommitted, tmp_dir

SCHEMA = "uavtrack-hdf5/1"
FPS = 5
HISTORY = 3
FOLDER = "hdf5"
COMPRESSION = {"compression": "gzip", "compression_opts": 1}


def episode_path(root: Path, episode_index: int) -> Path:
    """The HDF5 file of an episode."""
    return root / FOLDER / f"episode_{episode_index}.hdf5"


def staged_path(root: Path, episode_index: int) -> Path:
    """Where an episode's file is written before its commit moves it to :func:`episode_path`."""
    return tmp_dir(root) / f"episode_{episode_index}.hdf5"


def stage_file(root: Path, episode: RecordedEpisode) -> Path:
    """Writes an episode's file to its staged path; returns the path."""
    path = staged_path(root, episode.episode_index)
    path.parent.mkdir(exist_ok=True)
    write_episode(path, episode)
    return path


def write_episode(path: Path, episode: RecordedEpisode) -> None:
    """Writes one episode's HDF5 file at `path` (see the module docstring for the schema)."""
    frames = episode.camera()
    n = frames.shape[0]
    with h5py.File(path, "w") as f:
        _camera(f, "Observations/Images", frames)
        if episode.native_frames is not None:
            _camera(f, "Observations/ImagesNative", episode.native_frames)
        f.create_dataset("State", data=episode.state)
        prompts = np.array([episode.instruction.encode()] * n, dtype=object)
        f.create_dataset("Prompts", data=prompts, dtype=h5py.string_dtype("utf-8"))
        f.create_dataset("Action", data=episode.action, **COMPRESSION)
        f.create_dataset("ActionPlan", data=episode.plan, **COMPRESSION)
        f.create_dataset("TargetPose", data=episode.target_pose)
        f.create_dataset("TargetBox", data=episode.target_box)
        f.create_dataset("UAVPose", data=episode.uav_pose)
        f.create_dataset("Tracked", data=episode.tracked.astype(bool))
        f.attrs["schema"] = SCHEMA
        f.attrs["fps"] = FPS
        f.attrs["episode_index"] = episode.episode_index
        for key, value in episode.summary().items():
            f.attrs[key] = json.dumps(value) if key == "spec" else value


def _camera(f: h5py.File, group: str, frames: np.ndarray) -> None:
    """``group/cam_high`` (one compressed frame a chunk) and its three history datasets."""
    images = f.create_group(group)
    images.create_dataset("cam_high", data=frames, chunks=(1, *frames.shape[1:]), **COMPRESSION)
    for lag in range(1, HISTORY + 1):
        _history(images, frames.shape, lag)


def _history(images: h5py.Group, shape: tuple[int, ...], lag: int) -> None:
    """``frame(i-lag)``: a virtual dataset onto ``cam_high`` shifted by `lag` rows, 0 before.

    Made with the low-level API to switch off the object's creation time
    (``create_virtual_dataset`` keeps it), so that the same episode gives the same bytes.
    """
    n = shape[0]
    dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
    dcpl.set_fill_value(np.zeros((), dtype=np.uint8))
    dcpl.set_obj_track_times(False)
    if n > lag:
        count = (n - lag, *shape[1:])
        virtual = h5py.h5s.create_simple(shape)
        virtual.select_hyperslab((lag, 0, 0, 0), (1, 1, 1, 1), block=count)
        source = h5py.h5s.create_simple(shape)
        source.select_hyperslab((0, 0, 0, 0), (1, 1, 1, 1), block=count)
        target = f"{images.name.lstrip('/')}/cam_high".encode()
        dcpl.set_virtual(virtual, b".", target, source)
    space = h5py.h5s.create_simple(shape)
    h5py.h5d.create(images.id, f"frame(i-{lag})".encode(), h5py.h5t.NATIVE_UINT8, space, dcpl=dcpl)


def read_summary(path: Path) -> dict[str, Any]:
    """An episode file's facts (:meth:`RecordedEpisode.summary` with ``length``)."""
    with h5py.File(path, "r") as f:
        a = dict(f.attrs)
        out: dict[str, Any] = {}
        for key in (
            "key", "source", "town", "target_type", "distance", "instruction", "termination",
        ):  # fmt: skip
            v = a[key]
            out[key] = v.decode() if isinstance(v, bytes) else str(v)
        for key in ("success", "collision"):
            out[key] = bool(a[key])
        for key in ("steps", "tracked_steps"):
            out[key] = int(a[key])
        out["spec"] = json.loads(a["spec"])
        out["length"] = int(f["State"].shape[0])
    return out


@dataclass
class StagedHdf5:
    """An episode's HDF5 file written under ``.tmp/``."""

    episode_index: int
    tmp: Path
    final: Path


class Hdf5Writer:
    """Writes collected episodes as one HDF5 file each (see the module docstring)."""

    name = "hdf5"

    def __init__(self) -> None:
        self.root = Path()

    def committed(self, root: Path) -> int:
        """The number of episodes ``0 .. k-1`` whose files all exist."""
        k = 0
        while episode_path(root, k).exists():
            k += 1
        return k

    def open(self, root: Path, committed: int) -> list[dict[str, Any]]:
        """Prepares `root`; removes the files of episodes from `committed` on."""
        self.root = root
        folder = root / FOLDER
        folder.mkdir(parents=True, exist_ok=True)
        remove_uncommitted(folder.glob("episode_*.hdf5"), committed)
        return [read_summary(episode_path(root, k)) for k in range(committed)]

    def stage(self, episode: RecordedEpisode) -> Callable[[], StagedHdf5]:
        """Returns the job that writes the episode's file under ``.tmp/``."""
        root = self.root

        def job() -> StagedHdf5:
            k = episode.episode_index
            staged = StagedHdf5(k, staged_path(root, k), episode_path(root, k))
            if episode.media is not None and episode.media.hdf5 is not None:
                return staged  # written where it was recorded
            try:
                stage_file(root, episode)
            except BaseException:
                self.discard(staged)
                raise
            return staged

        return job

    def commit(self, staged: StagedHdf5) -> None:
        """Renames the file into place (its commit)."""
        os.replace(staged.tmp, staged.final)

    def discard(self, staged: StagedHdf5) -> None:
        """Removes the staged file."""
        staged.tmp.unlink(missing_ok=True)

    def close(self) -> None:
        """Removes the temporary folder."""
        shutil.rmtree(tmp_dir(self.root), ignore_errors=True)
