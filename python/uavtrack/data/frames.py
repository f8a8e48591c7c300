"""Random access to the frames of a dataset's per-episode MP4s, through PyAV.

Two ways to serve the frames of a 4-frame history, picked per reader (:class:`FrameSource`):

* ``episode``: decode an episode's whole video once, on its first use, and keep the decoded
  frames (uint8, ``T x 224 x 224 x 3``, 150 KB a frame, 75 MB a 500-frame episode) in an LRU
  of bounded size. Every later sample of a cached episode is a copy. Fastest when the decoded
  dataset fits the budget; it thrashes (a whole episode decoded for one sample) when it does
  not, so ``auto`` only picks it when every episode fits at once.
* ``window``: seek an open container to the keyframe at or before the oldest frame wanted and
  decode forward to the newest (the collection writes a keyframe every 2 frames, so at most
  5 frames for a 4-frame history). Memory is a few open decoders (an LRU of containers).

Both give the same pixels: H.264 decoding from an IDR keyframe is exact, and the tests
compare the two on every frame of an episode. Frame `i` is the frame whose presentation time
is ``i / fps`` (LeRobot's timestamp ``frame_index / fps``).
"""

from __future__ import annotations

from collections import OrderedDict
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import av
import numpy as np

from ..errors import DatasetReadError

Mode = Literal["auto", "episode", "window"]
MODES: tuple[str, ...] = ("auto", "episode", "window")
OPEN_CONTAINERS = 16


def _frame_index(pts: int | None, tb: Any, fps: int) -> int | None:
    if pts is None:
        return None
    return round(float(pts * tb) * fps)


def decode_all(path: Path, fps: int, length: int) -> np.ndarray:
    """All `length` frames of a video as uint8 [length, H, W, 3] RGB.

    Raises:
        DatasetReadError: the file cannot be decoded or holds another number of frames.
    """
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            tb = stream.time_base
            out: np.ndarray | None = None
            seen = 0
            for frame in container.decode(stream):
                i = _frame_index(frame.pts, tb, fps)
                if i is None or not 0 <= i < length:
                    raise DatasetReadError(
                        f"{path}: a frame at pts {frame.pts} (frame {i}) outside the "
                        f"episode's {length} frames"
                    )
                if out is None:
                    out = np.empty((length, frame.height, frame.width, 3), dtype=np.uint8)
                out[i] = frame.to_ndarray(format="rgb24")
                seen += 1
    except (av.error.FFmpegError, OSError) as e:
        raise DatasetReadError(f"{path}: cannot decode the video ({e})") from e
    if out is None or seen != length:
        raise DatasetReadError(
            f"{path}: {seen} frames decoded, expected the episode's {length} "
            "(meta/episodes.jsonl length)"
        )
    return out


class _Video:
    """One open video: seek to a keyframe, decode forward."""

    def __init__(self, path: Path, fps: int) -> None:
        self.path = path
        self.fps = fps
        try:
            self.container: Any = av.open(str(path))
        except (av.error.FFmpegError, OSError) as e:
            raise DatasetReadError(f"{path}: cannot open the video ({e})") from e
        self.stream = self.container.streams.video[0]
        # Frame threading would delay each of the few frames decoded per call.
        self.stream.thread_count = 1
        self.tb: Any = self.stream.time_base

    def read(self, lo: int, hi: int) -> dict[int, np.ndarray]:
        """Frames ``lo .. hi`` (inclusive) by frame index."""
        got: dict[int, np.ndarray] = {}
        try:
            self.container.seek(
                int(Fraction(lo, self.fps) / self.tb), stream=self.stream, backward=True
            )
            for frame in self.container.decode(self.stream):
                i = _frame_index(frame.pts, self.tb, self.fps)
                if i is None or i < lo:
                    continue
                got[i] = frame.to_ndarray(format="rgb24")
                if i >= hi:
                    break
        except av.error.FFmpegError as e:
            raise DatasetReadError(f"{self.path}: cannot decode the video ({e})") from e
        missing = [i for i in range(lo, hi + 1) if i not in got]
        if missing:
            raise DatasetReadError(
                f"{self.path}: frames {missing} not found; the video holds fewer frames than "
                "its episode's rows"
            )
        return got

    def close(self) -> None:
        self.container.close()


class FrameSource:
    """The frames of a dataset's episodes, by (episode, frame index).

    Not thread-safe: give each worker thread or process its own (a pickled copy starts with
    empty caches and no open files, so a ``torch`` DataLoader with workers works).

    Args:
        paths: The video of each episode, by episode index.
        lengths: Each episode's number of frames.
        fps: The frame rate (frame i is at i / fps seconds).
        frame_shape: (H, W, 3) of a frame.
        mode: ``auto``, ``episode`` or ``window`` (the module docstring).
        cache_bytes: The decoded-episode cache's budget in bytes (``episode`` mode).
    """

    def __init__(
        self,
        paths: list[Path],
        lengths: list[int],
        fps: int,
        frame_shape: tuple[int, int, int],
        mode: Mode = "auto",
        cache_bytes: int = 2**30,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"video mode {mode!r}; expected one of {', '.join(MODES)}")
        self.paths = paths
        self.lengths = lengths
        self.fps = fps
        self.frame_bytes = int(np.prod(frame_shape))
        self.cache_bytes = int(cache_bytes)
        total = sum(lengths) * self.frame_bytes
        largest = max(lengths, default=0) * self.frame_bytes
        if mode == "auto":
            mode = "episode" if total <= self.cache_bytes else "window"
        if mode == "episode" and largest > self.cache_bytes:
            raise ValueError(
                f"cache_bytes {self.cache_bytes} is below one decoded episode ({largest} bytes)"
            )
        self.mode: str = mode
        self._decoded: OrderedDict[int, np.ndarray] = OrderedDict()
        self._open: OrderedDict[int, _Video] = OrderedDict()
        self.decoded_episodes = 0  # whole-episode decodes so far (cache misses)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_decoded"] = OrderedDict()
        state["_open"] = OrderedDict()
        return state

    @property
    def cached_bytes(self) -> int:
        """Bytes of decoded frames held now."""
        return sum(a.nbytes for a in self._decoded.values())

    def episode(self, k: int) -> np.ndarray:
        """All frames of episode `k`, uint8 [T, H, W, 3].

        In ``episode`` mode this is the cache's own array, read-only.
        """
        hit = self._decoded.get(k)
        if hit is not None:
            self._decoded.move_to_end(k)
            return hit
        frames = decode_all(self.paths[k], self.fps, self.lengths[k])
        if self.mode == "episode":
            frames.flags.writeable = False  # the cache's copy: callers must not change it
            self.decoded_episodes += 1
            need = frames.nbytes
            while self._decoded and self.cached_bytes + need > self.cache_bytes:
                self._decoded.popitem(last=False)
            self._decoded[k] = frames
        return frames

    def window(self, k: int, lo: int, hi: int) -> np.ndarray:
        """Frames ``lo .. hi`` (inclusive) of episode `k`, uint8 [hi - lo + 1, H, W, 3]."""
        if not 0 <= lo <= hi < self.lengths[k]:
            raise IndexError(f"frames {lo}..{hi} of episode {k} of {self.lengths[k]} frames")
        if self.mode == "episode" or k in self._decoded:
            return self.episode(k)[lo : hi + 1]
        video = self._open.get(k)
        if video is None:
            video = _Video(self.paths[k], self.fps)
            self._open[k] = video
            while len(self._open) > OPEN_CONTAINERS:
                self._open.popitem(last=False)[1].close()
        else:
            self._open.move_to_end(k)
        got = video.read(lo, hi)
        return np.stack([got[i] for i in range(lo, hi + 1)])

    def close(self) -> None:
        """Closes the open videos and drops the cache."""
        for v in self._open.values():
            v.close()
        self._open.clear()
        self._decoded.clear()
