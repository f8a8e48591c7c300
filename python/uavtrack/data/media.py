"""An episode's heavy files written where it was recorded (``uavtrack collect --ray --shared-out``).

A Ray worker that records an episode can also encode its MP4, take its camera statistics and
write its HDF5 file straight into the collection's ``.tmp/`` folder, when ``--out`` is a path
every node of the cluster sees. The driver then receives the small arrays only, writes the
parquet and the metadata, and commits in episode order as in a local collection: the same
files, bit for bit, and the same crash safety, with the encoding spread over the workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from . import hdf5, lerobot
from .episode import EpisodeMedia, RecordedEpisode


def write_media(root: Path, episode: RecordedEpisode, formats: Sequence[str]) -> EpisodeMedia:
    """Writes the frame-heavy files of `episode` for `formats` under ``root/.tmp/``."""
    frames = episode.camera()
    video, stats, h5 = None, None, None
    if "lerobot" in formats:
        stats = lerobot.stage_video(root, episode.episode_index, frames)
        video = lerobot.staged_video_path(root, episode.episode_index)
    if "hdf5" in formats:
        h5 = hdf5.stage_file(root, episode)
    return EpisodeMedia(video=video, image_stats=stats, hdf5=h5)
