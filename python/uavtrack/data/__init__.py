"""Training datasets: expert episodes collected into LeRobot v2.1 (docs/DATASETS.md).

``uavtrack collect --out DIR`` (or :func:`collect`) records episodes of the built-in experts
in the Rust core and writes them through one :class:`EpisodeWriter` per format; every
collected episode can be replayed from its spec bit for bit (:func:`replay`).
:class:`LeRobotReader` and :class:`Hdf5Reader` serve a collected dataset to training
(numpy, pyarrow, PyAV, h5py; :func:`open_dataset` picks the format).
"""

from __future__ import annotations

from .collect import (
    COLLECT_META,
    DEFAULT_MIX,
    FORMATS,
    WRITERS,
    CollectConfig,
    collect,
    episode_source,
    make_config,
    parse_mix,
    plan_episodes,
    replay,
)
from .episode import SOURCES, EpisodeWriter, RecordedEpisode, Staged, record_episodes
from .hdf5 import Hdf5Writer
from .hdf5_reader import Hdf5Reader
from .lerobot import LeRobotWriter
from .reader import LeRobotReader, open_dataset
from .samples import SampleReader

__all__ = [
    "COLLECT_META",
    "DEFAULT_MIX",
    "FORMATS",
    "SOURCES",
    "WRITERS",
    "CollectConfig",
    "EpisodeWriter",
    "Hdf5Reader",
    "Hdf5Writer",
    "LeRobotReader",
    "LeRobotWriter",
    "RecordedEpisode",
    "SampleReader",
    "Staged",
    "collect",
    "episode_source",
    "make_config",
    "open_dataset",
    "parse_mix",
    "plan_episodes",
    "record_episodes",
    "replay",
]
