"""Evaluation suites: deterministic lists of episodes from a seed.

* ``seen``: the seen towns with the seen prompts (the paper's "Seen Maps" table).
* ``unseen``: the unseen towns (Town01, Town03, Town04; "Zero-shot performance on Unseen Maps").
* ``zero-shot``: the paper's 40 zero-shot prompts on the seen towns, grouped as verb / object /
  distance changed (the prompt-sensitivity analysis). Each prompt's episode is one whose
  target matches the prompt's base attribute and distance; the policy is given the unseen text.

The seen and unseen suites are :func:`uavtrack.episode_grid`: ``episodes_per_cell`` episodes per
(target, distance) cell spread round-robin over the towns. The zero-shot suite has
``episodes_per_cell`` episodes per prompt, also round-robin over the towns.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from .errors import InvalidParameterError, SamplingError
from .prompts import zero_shot_prompts
from .specs import DISTANCES, SEEN_TOWNS, TARGET_TYPES, UNSEEN_TOWNS, episode_grid, sample_spec

SUITES: tuple[str, ...] = ("seen", "unseen", "zero-shot")
DEFAULT_TOWNS: dict[str, tuple[str, ...]] = {
    "seen": SEEN_TOWNS,
    "unseen": UNSEEN_TOWNS,
    "zero-shot": SEEN_TOWNS,
}
DEFAULT_EPISODES_PER_CELL: dict[str, int] = {"seen": 20, "unseen": 20, "zero-shot": 5}
# --quick: every cell (or prompt) still runs, with the paper's 500-step horizon.
QUICK_EPISODES_PER_CELL: dict[str, int] = {"seen": 2, "unseen": 2, "zero-shot": 1}
# Zero-shot episodes search seeds for an episode with the prompt's target attribute.
_SEED_TRIES = 10_000


@dataclass(frozen=True)
class Episode:
    """One episode of a suite.

    Attributes:
        key: Stable identity within the suite (``"seen/00012"``); results and resume use it.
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


def _check(items: Sequence[str], allowed: Sequence[str], what: str) -> list[str]:
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        raise InvalidParameterError(
            f"invalid {what} {list(bad or items)!r}; expected a non-empty list of "
            f"{', '.join(allowed)}"
        )
    return list(items)


def _zero_shot(
    towns: Sequence[str],
    targets: Sequence[str],
    distances: Sequence[str],
    per_prompt: int,
    seed: int,
    options: dict[str, Any],
) -> list[Episode]:
    out = []
    for row, prompt in enumerate(zero_shot_prompts()):
        if prompt.target_type not in targets or prompt.distance not in distances:
            continue
        for k in range(per_prompt):
            town = towns[(row + k) % len(towns)]
            base = seed * 10**12 + row * 10**8 + k * 10**4
            for attempt in range(_SEED_TRIES):
                try:
                    spec = sample_spec(
                        town,
                        base + attempt,
                        prompt.target_type,
                        prompt.distance,
                        phrase=prompt.phrase,
                        **options,
                    )
                    break
                except SamplingError:
                    continue
            else:
                raise SamplingError(
                    f"no episode in {town} has a {prompt.phrase} with a valid start after "
                    f"{_SEED_TRIES} seeds (zero-shot prompt {row}: {prompt.text!r})"
                )
            spec["instruction"] = prompt.text
            out.append(
                Episode(
                    f"zero-shot/{row:02d}/{k:03d}", "zero-shot", prompt.group, prompt.base, spec
                )
            )
    return out


def build_suite(
    suite: str,
    *,
    towns: Sequence[str] | None = None,
    targets: Sequence[str] | None = None,
    distances: Sequence[str] | None = None,
    episodes_per_cell: int | None = None,
    quick: bool = False,
    seed: int = 0,
    **options: Any,
) -> list[Episode]:
    """The deterministic episode list of a suite.

    Args:
        suite: ``"seen"``, ``"unseen"`` or ``"zero-shot"``.
        towns: Override the suite's towns.
        targets: Target types to keep (default both).
        distances: Distance categories to keep (default all three).
        episodes_per_cell: Episodes per (target, distance) cell, or per prompt for zero-shot.
        quick: The quick preset: 2 episodes per cell (1 per prompt for zero-shot).
        seed: The suite seed; the same seed gives the same episodes, bit for bit.
        **options: Passed to :func:`uavtrack.sample_spec` (horizon, tolerance, d_min, ...).

    Raises:
        InvalidParameterError: an unknown suite, target, distance, or a count below 1.
        UnknownTownError: an unknown town.
    """
    from .specs import resolve_towns

    if suite not in SUITES:
        raise InvalidParameterError(f"unknown suite {suite!r}; expected one of {', '.join(SUITES)}")
    town_list = resolve_towns(list(towns) if towns is not None else list(DEFAULT_TOWNS[suite]))
    target_list = _check(list(targets or TARGET_TYPES), TARGET_TYPES, "targets")
    distance_list = _check(list(distances or DISTANCES), DISTANCES, "distances")
    if episodes_per_cell is None:
        episodes_per_cell = (QUICK_EPISODES_PER_CELL if quick else DEFAULT_EPISODES_PER_CELL)[suite]
    if not isinstance(episodes_per_cell, int) or not 1 <= episodes_per_cell <= 10_000:
        raise InvalidParameterError(
            f"invalid episodes_per_cell {episodes_per_cell!r}; expected an integer in [1, 10000]"
        )
    if suite == "zero-shot":
        return _zero_shot(town_list, target_list, distance_list, episodes_per_cell, seed, options)
    specs = episode_grid(town_list, target_list, distance_list, episodes_per_cell, seed, **options)
    return [
        Episode(f"{suite}/{i:05d}", suite, "", s["instruction"], s) for i, s in enumerate(specs)
    ]
