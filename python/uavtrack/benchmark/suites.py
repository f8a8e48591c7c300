"""Evaluation suites: deterministic lists of episodes from a seed.

* ``seen``: the seen towns with the seen prompts (the paper's "Seen Maps" table).
* ``unseen``: the unseen towns (Town01, Town03, Town04; "Zero-shot performance on Unseen Maps").
* ``zero-shot``: the paper's 40 zero-shot prompts on the seen towns, grouped as verb / object /
  distance changed (the prompt-sensitivity analysis). Each prompt's episode is one whose
  target matches the prompt's base attribute and distance; the policy is given the unseen text.

Every suite is the core's grid (``suite.rs``): ``episodes_per_cell`` episodes per cell (a
(target, distance) cell, or a zero-shot prompt) spread round-robin over the suite's towns. An
episode is defined by (suite, town, cell, index, seed) alone, so filters by town, target type,
distance or episode count select a subset of exactly the episodes of the full suite.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from ..checks import check_int, check_names
from ..errors import InvalidParameterError
from .prompts import zero_shot_prompts
from .protocol import resolve_protocol
from .specs import (
    DISTANCES,
    SEEN_TOWNS,
    TARGET_TYPES,
    UNSEEN_TOWNS,
    grid_episodes,
    standard_cells,
)

SUITES: tuple[str, ...] = ("seen", "unseen", "zero-shot")
DEFAULT_TOWNS: dict[str, tuple[str, ...]] = {
    "seen": SEEN_TOWNS,
    "unseen": UNSEEN_TOWNS,
    "zero-shot": SEEN_TOWNS,
}
DEFAULT_EPISODES_PER_CELL: dict[str, int] = {"seen": 20, "unseen": 20, "zero-shot": 5}
# --quick: every cell (or prompt) still runs, with the paper's 500-step horizon.
QUICK_EPISODES_PER_CELL: dict[str, int] = {"seen": 2, "unseen": 2, "zero-shot": 1}


@dataclass(frozen=True)
class Episode:
    """One episode of a suite.

    Attributes:
        key: Stable identity (``"seen/Town05/vehicle/close/0003"``, ``suite/town/cell/index``);
            results and resume use it.
        suite: The suite's name.
        group: The zero-shot substitution group (empty for the seen and unseen suites).
        base_prompt: The seen prompt the instruction derives from (the instruction itself
            outside zero-shot).
        spec: The episode spec; ``spec["instruction"]`` is what the policy is given.
    """

    key: str
    suite: str
    group: str
    base_prompt: str
    spec: dict[str, Any]

    @property
    def instruction(self) -> str:
        """The instruction the policy is given."""
        return self.spec["instruction"]

    def spec_json(self) -> str:
        """The spec as JSON text."""
        return json.dumps(self.spec)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-compatible dict."""
        return asdict(self)


def _zero_shot_cells() -> list[dict[str, Any]]:
    """One cell per zero-shot prompt: episodes whose target has the prompt's base attribute."""
    return [
        {
            "target_type": p.target_type,
            "distance": p.distance,
            "phrase": p.phrase,
            "label": f"p{row:02d}",
        }
        for row, p in enumerate(zero_shot_prompts())
    ]


def suite_cells(suite: str) -> list[dict[str, Any]]:
    """The canonical cells of a suite, in order."""
    return _zero_shot_cells() if suite == "zero-shot" else standard_cells()


def build_suite(
    suite: str,
    *,
    towns: Sequence[str] | None = None,
    targets: Sequence[str] | None = None,
    distances: Sequence[str] | None = None,
    episodes_per_cell: int | None = None,
    quick: bool = False,
    seed: int = 0,
    protocol: str | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> list[Episode]:
    """The deterministic episode list of a suite, or the subset that the filters select.

    Args:
        suite: ``"seen"``, ``"unseen"`` or ``"zero-shot"``.
        towns: Keep only these of the suite's towns.
        targets: Target types to keep (default both).
        distances: Distance categories to keep (default all three).
        episodes_per_cell: Episodes per (target, distance) cell of the full suite, or per
            prompt for zero-shot; with `towns`, only those towns' share of them is kept.
        quick: The quick preset: 2 episodes per cell (1 per prompt for zero-shot).
        seed: The suite seed; the same seed gives the same episodes, bit for bit.
        protocol: A preset name or protocol dict (see :mod:`uavtrack.benchmark.protocol`).
        **overrides: Protocol readings changed on top of `protocol` (horizon, d_min, fov, ...).

    Raises:
        InvalidParameterError: an unknown suite, target, distance, a town outside the suite,
            or a count out of range.
        UnknownTownError: an unknown town.
    """
    from .specs import resolve_towns

    if suite not in SUITES:
        raise InvalidParameterError(f"unknown suite {suite!r}; expected one of {', '.join(SUITES)}")
    suite_towns = list(DEFAULT_TOWNS[suite])
    keep_towns = None
    if towns is not None:
        keep_towns = resolve_towns(towns if isinstance(towns, str) else list(towns))
        outside = [t for t in keep_towns if t not in suite_towns]
        if outside:
            raise InvalidParameterError(
                f"town {', '.join(outside)} is not a town of the {suite} suite; expected "
                f"some of {', '.join(suite_towns)}"
                + (" (the unseen towns are the unseen suite)" if suite != "unseen" else "")
            )
    target_list = check_names("targets", TARGET_TYPES if targets is None else targets, TARGET_TYPES)
    distance_list = check_names(
        "distances", DISTANCES if distances is None else distances, DISTANCES
    )
    if episodes_per_cell is None:
        episodes_per_cell = (QUICK_EPISODES_PER_CELL if quick else DEFAULT_EPISODES_PER_CELL)[suite]
    episodes_per_cell = check_int("episodes_per_cell", episodes_per_cell, 1, 10_000)
    cells = suite_cells(suite)
    keep_cells = [
        i
        for i, c in enumerate(cells)
        if c["target_type"] in target_list and c["distance"] in distance_list
    ]
    prompts = zero_shot_prompts()
    episodes = []
    for e in grid_episodes(
        suite,
        suite_towns,
        cells,
        episodes_per_cell,
        seed,
        resolve_protocol(protocol, **overrides),
        keep_towns=keep_towns,
        keep_cells=keep_cells,
    ):
        spec = e["spec"]
        if suite == "zero-shot":
            prompt = prompts[e["cell"]]
            spec["instruction"] = prompt.text
            episodes.append(Episode(e["key"], suite, prompt.group, prompt.base, spec))
        else:
            episodes.append(Episode(e["key"], suite, "", spec["instruction"], spec))
    return episodes
