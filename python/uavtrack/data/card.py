"""The dataset card: ``README.md`` in a collection's folder.

It says what the folder holds (episodes and frames per town, target type, distance and
source, successes), how it was made (the exact command, the protocol, the package version)
and how to load it. It is rewritten atomically whenever a collection ends, however it ends.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import _core
from ..benchmark.protocol import describe, protocol_label

if TYPE_CHECKING:
    from .collect import CollectConfig


def _table(title: str, episodes: Sequence[dict[str, Any]], field: str) -> list[str]:
    eps: Counter[str] = Counter()
    frames: Counter[str] = Counter()
    wins: Counter[str] = Counter()
    for e in episodes:
        eps[e[field]] += 1
        frames[e[field]] += int(e["length"])
        wins[e[field]] += bool(e["success"])
    lines = [f"| {title} | episodes | frames | successes |", "| --- | ---: | ---: | ---: |"]
    for name in sorted(eps):
        lines.append(f"| {name} | {eps[name]} | {frames[name]} | {wins[name]} |")
    return [*lines, ""]


def card_text(config: CollectConfig, episodes: Sequence[dict[str, Any]]) -> str:
    """The card of a collection whose committed episodes are `episodes` (summaries)."""
    frames = sum(int(e["length"]) for e in episodes)
    size = f"--episodes {config.episodes}" if config.episodes else f"--frames {config.frames}"
    mix = ", ".join(f"{k} {v:g}" for k, v in config.mix.items())
    lines = [
        "---",
        "license: apache-2.0",
        "task_categories: [robotics]",
        "tags: [LeRobot, uavtrack, uav-tracking, vision-language-action]",
        "---",
        "",
        "# uavtrack expert dataset",
        "",
        "Language-guided embodied UAV tracking demonstrations collected in uavtrack's "
        "closed-loop benchmark (after UAV-Track VLA) by its privileged experts: `expert` "
        "(steps quantised to the human demonstrations' step sizes; the continuous plan is "
        "stored beside the executed chunk as `action.plan`) and `perturbed` (continuous "
        "noise with a 0.6 regression toward the anchor pose, suspended near obstacles; "
        "`action.plan` holds the clean expert's plan from each state the noise led to).",
        "",
        f"- **Episodes:** {len(episodes)}; **frames:** {frames} (5 Hz)",
        f"- **Formats:** {', '.join(config.formats)} (layout: docs/DATASETS.md of uavtrack)"
        + ("; HDF5 with the native 800x600 frames" if config.native else ""),
        f"- **Towns:** {', '.join(config.towns)}; **mix:** {mix}; **seed:** {config.seed}",
        f"- **Protocol:** {protocol_label(config.protocol)}. {describe(config.protocol)}",
        f"- **Package:** uavtrack {_core.__version__}",
        f"- **Requested size:** `{size}`",
        "",
        "## Command",
        "",
        "```",
        config.command or "uavtrack collect (called from Python)",
        "```",
        "",
        "## Counts",
        "",
        *_table("town", episodes, "town"),
        *_table("target type", episodes, "target_type"),
        *_table("distance", episodes, "distance"),
        *_table("source", episodes, "source"),
        "## Loading",
        "",
        *_loading(config.formats),
        "Every episode's spec is in its metadata; replaying it with its source "
        "(`uavtrack.data.replay`) gives the same rows bit for bit.",
        "",
    ]
    return "\n".join(lines)


def _loading(formats: Sequence[str]) -> list[str]:
    out = []
    if "lerobot" in formats:
        out += [
            "```python",
            "from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lerobot 0.3.3",
            'ds = LeRobotDataset("uavtrack/expert", root="<this folder>", video_backend="pyav",',
            '                    delta_timestamps={"observation.images.cam_high": '
            "[-0.6, -0.4, -0.2, 0.0]})",
            "```",
            "",
        ]
    if "hdf5" in formats:
        out += [
            "```python",
            "import h5py  # one file per episode: hdf5/episode_N.hdf5",
            'with h5py.File("<this folder>/hdf5/episode_0.hdf5") as f:',
            '    frames, state = f["Observations/Images/cam_high"][:], f["State"][:]',
            "```",
            "",
        ]
    return out


def write_card(root: Path, config: CollectConfig, episodes: Sequence[dict[str, Any]]) -> None:
    """Writes ``README.md`` in `root` atomically.

    Raises:
        OSError: it cannot be written (the temporary file is removed).
    """
    path = root / "README.md"
    tmp = root / ".README.md.tmp"
    try:
        tmp.write_text(card_text(config, episodes), encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise
