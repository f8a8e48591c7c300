"""The sample interface both training readers share (:class:`SampleReader`).

A reader holds every table column of its dataset in memory as numpy arrays, one row per 5 Hz
observation over all episodes, and gets the frames from a :class:`FrameProvider`; it serves
row `t` of an episode as the harness feeds the policy at t: frames t-3 .. t, black where
t-3+j < 0 (``feed.rs``), plus the row's values. :class:`~uavtrack.data.LeRobotReader` reads
LeRobot v2.1 (frames from MP4s), :class:`~uavtrack.data.Hdf5Reader` the HDF5 files.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from ..benchmark.protocol import HISTORY_FRAMES


class FrameProvider(Protocol):
    """The frames of a dataset's episodes by (episode, frame index)."""

    def window(self, k: int, lo: int, hi: int) -> np.ndarray:
        """Frames ``lo .. hi`` (inclusive) of episode `k`, uint8 [hi - lo + 1, H, W, 3]."""

    def episode(self, k: int) -> np.ndarray:
        """Every frame of episode `k`, uint8 [T, H, W, 3]."""

    def close(self) -> None:
        """Closes open files and drops caches."""


class SampleReader:
    """Random access to a dataset's rows as training samples (see the module docstring).

    ``len(reader)`` is the number of rows (frames); ``reader[i]`` is global row `i`.
    Subclasses set the attributes in their ``__init__`` through :meth:`_setup`.

    Attributes:
        columns: Column name -> numpy array over all rows (``episode_index``,
            ``frame_index`` and ``task_index`` among them).
        tasks: The instructions, by task index.
        lengths: Each episode's number of rows.
        frame_shape: (H, W, 3) of a frame.
        frames: Where the frames come from.
    """

    columns: dict[str, np.ndarray]
    tasks: list[str]
    lengths: list[int]
    frame_shape: tuple[int, int, int]
    frames: FrameProvider

    def _setup(self) -> None:
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)]).astype(np.int64)
        self.row_episode = self.columns["episode_index"]
        self.row_frame = self.columns["frame_index"]

    def __len__(self) -> int:
        return int(self.starts[-1])

    @property
    def num_episodes(self) -> int:
        """The number of (committed) episodes."""
        return len(self.lengths)

    def episode_rows(self, k: int) -> range:
        """The global rows of episode `k`."""
        return range(int(self.starts[k]), int(self.starts[k + 1]))

    def _row(self, i: int) -> int:
        n = len(self)
        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise TypeError(f"row index {i!r}; expected an int")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"row {i} of a dataset of {n} rows")
        return j

    def history(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Row `i`'s 4-frame history and its padding mask.

        Returns:
            uint8 [4, H, W, 3], frames t-3 .. t (black before the episode's first frame), and
            bool [4], True for a black (padding) frame.
        """
        images = np.empty((HISTORY_FRAMES, *self.frame_shape), dtype=np.uint8)
        is_pad = np.empty(HISTORY_FRAMES, dtype=bool)
        self._fill(self._row(i), images, is_pad)
        return images, is_pad

    def _fill(self, j: int, images: np.ndarray, is_pad: np.ndarray) -> None:
        """Writes row `j`'s history into `images` and its padding mask into `is_pad`."""
        k, t = int(self.row_episode[j]), int(self.row_frame[j])
        lo = max(0, t - HISTORY_FRAMES + 1)
        pad = HISTORY_FRAMES - (t - lo + 1)
        images[:pad] = 0
        images[pad:] = self.frames.window(k, lo, t)
        is_pad[:] = np.arange(HISTORY_FRAMES) < pad

    def __getitem__(self, i: int) -> dict[str, Any]:
        """Global row `i` as a sample.

        Returns:
            ``images`` uint8 [4, H, W, 3] (frames t-3 .. t, black before the episode),
            ``image_is_pad`` bool [4], ``state`` float32 [4] (S_t), ``actions`` float32
            [25, 4] (the executed chunk), ``plan`` float32 [25, 4] (the continuous plan, if
            the dataset has it), ``target_pose`` float32 [4] (P_t), ``target_box`` float32 [4]
            (the target's box in frame t, zeros when not in view), ``uav_pose`` float32 [4],
            ``tracked`` bool, ``instruction`` str, and the ints ``episode_index``,
            ``frame_index``, ``index``, ``task_index`` (``timestamp`` a float).
        """
        j = self._row(i)
        images, is_pad = self.history(j)
        out: dict[str, Any] = {"images": images, "image_is_pad": is_pad}
        for key, col in self.columns.items():
            v = col[j]
            out[key] = v.copy() if v.ndim else v.item()
        out["instruction"] = self.tasks[int(self.columns["task_index"][j])]
        return out

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Rows `indices` stacked: ``images`` uint8 [B, 4, H, W, 3], ``state`` [B, 4], ...

        ``instruction`` is a list of B strings; the other keys are arrays with a leading B.
        """
        rows = [self._row(int(i)) for i in np.asarray(indices).reshape(-1)]
        b = len(rows)
        images = np.empty((b, HISTORY_FRAMES, *self.frame_shape), dtype=np.uint8)
        is_pad = np.empty((b, HISTORY_FRAMES), dtype=bool)
        for n, j in enumerate(rows):
            self._fill(j, images[n], is_pad[n])
        idx = np.asarray(rows, dtype=np.int64)
        out: dict[str, Any] = {"images": images, "image_is_pad": is_pad}
        for key, col in self.columns.items():
            out[key] = col[idx]
        out["instruction"] = [self.tasks[int(t)] for t in self.columns["task_index"][idx]]
        return out

    def sample(self, batch_size: int, rng: np.random.Generator | None = None) -> dict[str, Any]:
        """A batch of `batch_size` rows drawn uniformly with replacement (see :meth:`batch`)."""
        g = np.random.default_rng() if rng is None else rng
        return self.batch(g.integers(0, len(self), size=int(batch_size)))

    def episode_frames(self, k: int) -> np.ndarray:
        """Every frame of episode `k` as stored (decoded for a video), uint8 [T, H, W, 3]."""
        if not 0 <= k < self.num_episodes:
            raise IndexError(f"episode {k} of {self.num_episodes}")
        return self.frames.episode(k)

    def close(self) -> None:
        """Closes the open files and frees the cached frames."""
        self.frames.close()

    def __enter__(self) -> SampleReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
