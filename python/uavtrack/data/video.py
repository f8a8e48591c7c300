"""MP4 (H.264) encoding and decoding of policy frames through PyAV.

Frame `i` of an episode is at ``pts = i`` in a ``1 / fps`` time base (``i / fps`` seconds),
as LeRobot's decoders expect. The encoder runs single-threaded with fixed options, so the same
frames give the same bytes (a resumed collection equals an uninterrupted one); parallelism
comes from encoding several episodes at once, and PyAV releases the GIL while it encodes.

The settings (``VIDEO_OPTIONS``) are chosen by measurement (``benchmarks/collect_bench.py``,
docs/DATASETS.md): H.264 ``veryfast`` at CRF 23 with a keyframe every 2 frames (LeRobot's GOP)
so that a 4-frame history decodes from at most one keyframe back, and without x264's
macroblock-tree rate control: with this GOP it reads uninitialised memory, so the same frames
gave other bytes now and then (the same pixels once decoded); ``MALLOC_PERTURB_=1`` changed
every episode's bytes with it on and none with it off (tests/test_collect.py). Off, the
videos are about 17% larger (2.8 against 2.4 KiB a frame) with a mean pixel error of 1.51
against 1.57 (BENCHMARKS.md, "Dataset collection").
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

CODEC = "libx264"
PIX_FMT = "yuv420p"
VIDEO_OPTIONS: dict[str, str] = {
    "preset": "veryfast",
    "crf": "23",
    "g": "2",
    "bf": "0",
    "mbtree": "0",  # deterministic bytes (see above)
}


def encode_mp4(
    frames: np.ndarray,
    path: Path,
    fps: int,
    *,
    codec: str = CODEC,
    options: dict[str, str] | None = None,
) -> None:
    """Encodes uint8 [T, H, W, 3] RGB frames into an MP4 at `path` (frame i at i / fps).

    Raises:
        OSError: the file cannot be written (a full disk, say).
    """
    n, h, w, _ = frames.shape
    with av.open(str(path), mode="w", format="mp4") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width = w
        stream.height = h
        stream.pix_fmt = PIX_FMT
        stream.options = dict(VIDEO_OPTIONS if options is None else options)
        stream.codec_context.time_base = Fraction(1, fps)
        stream.thread_count = 1
        for i in range(n):
            frame = av.VideoFrame.from_ndarray(frames[i], format="rgb24")
            frame.pts = i
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))


def decode_mp4(path: Path | str, indices: Sequence[int] | None = None, fps: int = 5) -> np.ndarray:
    """Decodes frames of an MP4 as uint8 [N, H, W, 3] RGB.

    Args:
        path: The video.
        indices: Frame numbers to return (any order, repeats allowed); all frames if None.
            Decoding seeks to the keyframe before the first one wanted and stops after the
            last.
        fps: The video's frame rate (frame i is at i / fps seconds).
    """
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        if indices is None:
            return np.stack([f.to_ndarray(format="rgb24") for f in container.decode(stream)])
        wanted = sorted(set(int(i) for i in indices))
        got: dict[int, np.ndarray] = {}
        tb: Any = stream.time_base
        first, last = wanted[0], wanted[-1]
        if first > 0:
            container.seek(int(Fraction(first, fps) / tb), stream=stream, backward=True)
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            i = round(float(frame.pts * tb) * fps)
            if i in wanted:
                got[i] = frame.to_ndarray(format="rgb24")
            if i >= last:
                break
        missing = [i for i in wanted if i not in got]
        if missing:
            raise ValueError(f"{path}: frames {missing} not found (the video has fewer frames)")
        return np.stack([got[int(i)] for i in indices])


def video_info(fps: int, height: int, width: int, codec: str = CODEC) -> dict[str, Any]:
    """The ``info`` of a video feature in LeRobot's ``meta/info.json``.

    The keys and values LeRobot's ``get_video_info`` reads back from the file: codec
    canonical name, pixel format, fps, channels, no audio.
    """
    return {
        "video.height": height,
        "video.width": width,
        "video.codec": av.codec.Codec(codec, "w").canonical_name,
        "video.pix_fmt": PIX_FMT,
        "video.is_depth_map": False,
        "video.fps": fps,
        "video.channels": 3,
        "has_audio": False,
    }
