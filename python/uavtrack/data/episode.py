"""One recorded episode and the interface every dataset writer implements.

A collection records episodes in the Rust core (:func:`record_episodes`) and hands each one,
in episode order, to every writer of the collection's formats. A writer turns an episode into
its files in two phases, so that the heavy work (video encoding, compression) runs on worker
threads while the next episodes are recorded, and the dataset only ever grows by whole
episodes:

* :meth:`EpisodeWriter.stage` is called in episode order on the main thread. It does the
  cheap bookkeeping that depends on the order (task indices, say) and returns a job.
* The job runs on a worker thread and writes the episode's files under temporary names that
  no reader picks up; it returns a :class:`Staged` handle.
* :meth:`EpisodeWriter.commit` is called in episode order on the main thread: it renames the
  files into place and records the episode in the metadata, the metadata file that marks the
  commit last. :meth:`EpisodeWriter.discard` removes a staged episode that is not committed.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np

from .. import _core
from ..benchmark.protocol import TICKS_PER_STEP
from ..errors import InternalError

# The paper's two (the quantised expert and its perturbed twin) and ours: `wander`, the clean
# expert holding a slowly drifting offset from its viewpoint and from facing the target, and
# `servo`, the servo baseline on the true pose with 1 m of noise per step (a pursuit's states,
# labelled by the expert's plan).
SOURCES: tuple[str, ...] = ("expert", "perturbed", "wander", "servo")
# The sources a mix names only where asked for (the mix is part of a collection's identity).
OPTIONAL_SOURCES: tuple[str, ...] = ("wander", "servo")


@dataclass(frozen=True)
class EpisodeMedia:
    """An episode's heavy files, already written where it was recorded.

    A Ray worker writing into a shared ``--out`` leaves them under the collection's ``.tmp/``;
    the writers only move them into place and the driver never holds the frames.

    Attributes:
        video: The staged MP4 of the LeRobot camera, or None.
        image_stats: The camera frames' statistics (LeRobot's, before encoding), or None.
        hdf5: The staged HDF5 file, or None.
    """

    video: Path | None = None
    image_stats: dict[str, np.ndarray] | None = None
    hdf5: Path | None = None


@dataclass
class RecordedEpisode:
    """One expert episode, row `t` being observation `t` and the chunk chosen from it.

    Attributes:
        episode_index: The episode's number in the collection (0-based, contiguous).
        frame_offset: The global index of its first row (the frames of all earlier episodes).
        key: The collection slot (``collect/Town05/vehicle/close/0003``).
        source: ``"expert"`` (quantised to the human step sizes), ``"perturbed"``,
            ``"wander"`` or ``"servo"``.
        spec: The episode spec; replaying it with `source` gives these rows bit for bit.
        result: The core's episode result (success, termination, steps, measures...).
        frames: uint8 [T, 224, 224, 3], the current policy frame, letterboxed as the harness
            feeds it (the newest of the 4 history frames); None when `media` holds its files.
        state: float32 [T, 4], ``S_t`` (vx, vy, vz in m/s, yaw rate in rad/s, body frame).
        action: float32 [T, 25, 4], the executed chunk (dx, dy, dz in m, dyaw in rad from the
            pose at t, egocentric), as the policy contract's ``actions``.
        plan: float32 [T, 25, 4], the clean expert's continuous plan from the same state:
            `action` before quantisation for ``expert``, the unperturbed answer for
            ``perturbed`` (DART's label).
        target_pose: float32 [T, 4], ``P_t`` (the target in the UAV body frame).
        target_box: float32 [T, 4], the target's projected box in the policy frame (x0, y0,
            x1, y1 in pixels of the letterboxed 224x224 frame), all zeros where the target is
            not in view (outside the field of view or hidden whole): the grounding label.
        uav_pose: float32 [T, 4], the UAV's absolute pose (x, y, z in m, yaw in rad).
        tracked: bool [T], whether observation `t` was tracked (row 0: the start preview).
        native_frames: uint8 [T, 600, 800, 3], the same views at the camera's native size
            (the paper's HDF5 resolution), or None when not asked for.
        media: The files already written from the frames elsewhere (:class:`EpisodeMedia`).
    """

    episode_index: int
    frame_offset: int
    key: str
    source: str
    spec: dict[str, Any]
    result: dict[str, Any]
    frames: np.ndarray | None
    state: np.ndarray
    action: np.ndarray
    plan: np.ndarray
    target_pose: np.ndarray
    target_box: np.ndarray
    uav_pose: np.ndarray
    tracked: np.ndarray
    native_frames: np.ndarray | None = None
    media: EpisodeMedia | None = None

    @property
    def length(self) -> int:
        """The number of rows (5 Hz frames)."""
        return int(self.tracked.shape[0])

    def camera(self) -> np.ndarray:
        """The policy frames; only an episode whose files were not written elsewhere has them."""
        if self.frames is None:
            raise InternalError(
                f"episode {self.episode_index}'s frames stayed where it was recorded"
            )
        return self.frames

    @property
    def instruction(self) -> str:
        """The instruction the policy is given (the task)."""
        return str(self.spec["instruction"])

    def summary(self) -> dict[str, Any]:
        """The per-episode facts every format records beside the frames."""
        r = self.result
        return {
            "key": self.key,
            "source": self.source,
            "town": self.spec["town"],
            "target_type": self.spec["target_type"],
            "distance": self.spec["distance"],
            "instruction": self.instruction,
            "success": bool(r["success"]),
            "termination": r["termination"],
            "steps": int(r["steps"]),
            "tracked_steps": int(r["tracked_steps"]),
            "collision": bool(r["collision"]),
            "spec": self.spec,
        }


def record_episodes(
    specs: Sequence[dict[str, Any]],
    sources: Sequence[str],
    threads: int = 0,
    native: bool = False,
) -> list[dict[str, Any]]:
    """Runs and records episodes with the built-in expert in parallel (GIL released).

    Args:
        specs: Episode specs.
        sources: One of :data:`SOURCES` per spec.
        threads: Worker threads of the core's pool (0 = all cores).
        native: Also render each row's view at 800x600 (``native_frames``).

    Returns:
        One dict per episode, in order: the arrays of :class:`RecordedEpisode` (``frames``,
        ``state``, ``action``, ``plan``, ``target_pose``, ``target_box``, ``uav_pose``,
        ``tracked``), ``spec``
        and ``result``.
    """
    raw = _core.record_expert_episodes(
        [json.dumps(s) for s in specs], list(sources), threads, TICKS_PER_STEP, native
    )
    out = []
    for d in raw:
        d["spec"] = json.loads(d.pop("spec_json"))
        d["result"] = json.loads(d.pop("result_json"))
        out.append(d)
    return out


class Staged(Protocol):
    """A staged episode: its files written under temporary names, not yet committed."""

    episode_index: int


S = TypeVar("S", bound=Staged)


class EpisodeWriter(Protocol[S]):
    """The per-episode interface of a dataset format (LeRobot v2.1, HDF5, ...).

    A writer is opened on a dataset folder, told how many episodes the collection has
    committed (it drops anything of its own beyond them, left by a kill), then fed every
    further episode in order. See the module docstring for the threading rules.
    """

    name: str

    def open(self, root: Path, committed: int) -> list[dict[str, Any]]:
        """Prepares `root` for writing; keeps the first `committed` episodes, drops the rest.

        Returns:
            The committed episodes' facts in order (:meth:`RecordedEpisode.summary` with
            ``length``), for the dataset card and the global frame index.
        """

    def committed(self, root: Path) -> int:
        """How many episodes this format has committed in `root` (0 for none)."""

    def stage(self, episode: RecordedEpisode) -> Callable[[], S]:
        """In order, main thread: bookkeeping; returns the job that writes temporary files."""

    def commit(self, staged: S) -> None:
        """In order, main thread: moves the files into place and records the episode."""

    def discard(self, staged: S) -> None:
        """Removes a staged episode's temporary files."""

    def close(self) -> None:
        """Finishes the metadata (called once, after the last commit or on an error)."""


def tmp_dir(root: Path) -> Path:
    """The folder of a dataset's temporary files (hidden, outside every data folder)."""
    return root / ".tmp"


def remove_uncommitted(files: Iterable[Path], committed: int) -> None:
    """Deletes the ``episode_<k>.*`` files among `files` whose episode ``k`` is not committed.

    Resuming keeps episodes ``0 .. committed-1``; files of later episodes (an episode past the
    commit mark after a kill) are removed so that they are written again.
    """
    for f in files:
        try:
            k = int(f.stem.split("_")[-1])
        except ValueError:
            continue
        if k >= committed:
            f.unlink()
