"""Per-epoch checkpoints in a run folder, resuming, and the device (the heads' trainings).

:class:`EpochCheckpoint` keeps ``latest.pt`` (the named parts' state dicts, the epoch done and
the run's configuration), writes ``config.json`` and opens ``train.log``; a run folder that
holds another configuration's run is refused rather than overwritten. A run saved before a
setting existed matches where the setting has its default (what the run did then).
:func:`training_device` puts a training on the GPU when there is one; nothing needs one.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

import torch


def config_dict(cfg: Any) -> dict[str, Any]:
    """A dataclass configuration as JSON reads it back (tuples as lists)."""
    out: dict[str, Any] = json.loads(json.dumps(asdict(cfg)))
    return out


def training_device(name: str = "auto") -> torch.device:
    """Where a training runs: ``auto`` takes the GPU when there is one, else the CPU.

    Raises:
        ValueError: `name` is not ``auto``, ``cpu`` or ``cuda``, or ``cuda`` without a GPU.
    """
    if name not in ("auto", "cpu", "cuda"):
        raise ValueError(f"device {name!r}: expected auto, cpu or cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda': torch sees no GPU here; use auto or cpu")
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


def defaults(cfg: Any) -> dict[str, Any]:
    """The fields of a dataclass `cfg` that have defaults, as :func:`config_dict` writes them.

    Nested dataclasses give their own defaults' dicts.
    """
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            out[f.name] = defaults(value)
        elif f.default is not dataclasses.MISSING:
            out[f.name] = json.loads(json.dumps(f.default))
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = json.loads(json.dumps(f.default_factory()))
    return out


def same_run(saved: dict[str, Any], current: dict[str, Any], fallback: dict[str, Any]) -> bool:
    """Whether a saved configuration is `current`'s, a key it lacks taken from `fallback`."""
    if set(saved) - set(current):
        return False
    for key, value in current.items():
        if key not in saved:
            if key not in fallback or fallback[key] != value:
                return False
        elif isinstance(value, dict) and isinstance(saved[key], dict):
            if not same_run(saved[key], value, fallback.get(key, {})):
                return False
        elif saved[key] != value:
            return False
    return True


class EpochCheckpoint:
    """``out/latest.pt`` of a run of `cfg`, holding the state dicts of `parts`.

    Args:
        out: The run folder (made if missing).
        cfg: The run's configuration (a dataclass).
        kind: What the run trains, for the messages ("grounding", "tracking").
        parts: Name to object with ``state_dict`` / ``load_state_dict`` (model, optimiser,
            scheduler), saved and restored under those names.
    """

    def __init__(self, out: str | Path, cfg: Any, kind: str, parts: dict[str, Any]) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.config = config_dict(cfg)
        self.defaults = defaults(cfg)
        self.kind = kind
        self.parts = parts
        self.path = self.out / "latest.pt"

    def resume(self) -> int:
        """Loads the last epoch's parts, when there is one; returns the epochs already done.

        Raises:
            ValueError: the folder holds a run of another configuration.
        """
        start = 0
        if self.path.is_file():
            ck = torch.load(self.path, map_location="cpu", weights_only=False)
            if not same_run(ck["config"], self.config, self.defaults):
                raise ValueError(
                    f"{self.out} holds a {self.kind} run of another configuration "
                    f"({ck['config']}); use another folder or the same configuration"
                )
            for name, part in self.parts.items():
                part.load_state_dict(ck[name])
            start = int(ck["epoch"])
        (self.out / "config.json").write_text(json.dumps(self.config, indent=1) + "\n")
        return start

    def log(self) -> TextIO:
        """``train.log``, opened for appending."""
        return (self.out / "train.log").open("a")

    def save(self, epoch: int) -> None:
        """Writes the parts after `epoch` epochs."""
        state = {name: part.state_dict() for name, part in self.parts.items()}
        torch.save(state | {"epoch": epoch, "config": self.config}, self.path)
