"""Episode specs: sampling, validation and deterministic grids of episodes."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from typing import Any

from . import _core

TARGET_TYPES: tuple[str, ...] = ("vehicle", "pedestrian")
DISTANCES: tuple[str, ...] = ("close", "suitable", "far")
SEEN_TOWNS: tuple[str, ...] = tuple(_core.SEEN_TOWNS)
UNSEEN_TOWNS: tuple[str, ...] = tuple(_core.UNSEEN_TOWNS)
ALL_TOWNS: tuple[str, ...] = tuple(_core.ALL_TOWNS)

Spec = dict[str, Any]


def sample_spec(
    town: str,
    seed: int,
    target_type: str,
    distance: str,
    *,
    generic_phrase: float = 0.1,
    lookalike_keep: float = 0.15,
    horizon: int = 500,
    tolerance: int = 15,
    d_min: float = 0.0,
    phrase: str | None = None,
) -> Spec:
    """Samples one episode: target, instruction, start pose and weather, deterministic in `seed`.

    Args:
        town: One of :data:`ALL_TOWNS`.
        seed: Episode seed; the same seed gives the same episode bit for bit.
        target_type: ``"vehicle"`` or ``"pedestrian"``.
        distance: ``"close"``, ``"suitable"`` or ``"far"``.
        generic_phrase: Probability of a plain "vehicle" / "pedestrian" instruction.
        lookalike_keep: Probability that a distractor sharing the target's phrase keeps it.
        horizon: Steps of a successful episode (the paper's appendix: 500).
        tolerance: Consecutive untracked steps that make a fatal failure (15).
        d_min: Lower bound of the tracking distance range in metres.
        phrase: Ask for a target with this attribute phrase (a seen phrase, for example
            ``"red bicycle"``; a plain ``"vehicle"`` or ``"pedestrian"`` takes any actor of
            the type). An episode without such an actor is a :class:`SamplingError`.

    Returns:
        The spec as a JSON-compatible dict.

    Raises:
        UnknownTownError: `town` is not a known town.
        InvalidParameterError: another argument is out of range.
        SamplingError: no valid start pose (or no actor with `phrase`) could be found.
    """
    text = _core.sample_spec(
        town,
        int(seed),
        target_type,
        distance,
        generic_phrase=generic_phrase,
        lookalike_keep=lookalike_keep,
        horizon=horizon,
        tolerance=tolerance,
        d_min=d_min,
        phrase=phrase,
    )
    return json.loads(text)


def spec_to_json(spec: Spec | str) -> str:
    """Validates a spec (dict or JSON text) and returns its normalised JSON.

    Raises:
        SpecError: the spec is malformed or inconsistent.
    """
    text = spec if isinstance(spec, str) else json.dumps(spec)
    return _core.validate_spec(text)


def resolve_towns(towns: str | Iterable[str]) -> list[str]:
    """Expands ``"seen"``, ``"unseen"``, ``"all"`` or a comma list into town names.

    Raises:
        UnknownTownError: a name is not a known town.
    """
    from .errors import UnknownTownError

    if isinstance(towns, str):
        named = {"seen": SEEN_TOWNS, "unseen": UNSEEN_TOWNS, "all": ALL_TOWNS}
        if towns in named:
            return list(named[towns])
        towns = [t.strip() for t in towns.split(",") if t.strip()]
    out = list(towns)
    for t in out:
        if t not in ALL_TOWNS:
            expected = ", ".join(ALL_TOWNS)
            raise UnknownTownError(
                f"unknown town {t!r}; expected one of {expected}, 'seen', 'unseen', 'all'"
            )
    if not out:
        raise UnknownTownError("no towns given; expected at least one town name")
    return out


def episode_grid(
    towns: Sequence[str],
    targets: Sequence[str] = TARGET_TYPES,
    distances: Sequence[str] = DISTANCES,
    episodes_per_cell: int = 20,
    seed: int = 0,
    **options: Any,
) -> list[Spec]:
    """A deterministic list of episodes, `episodes_per_cell` per (target, distance) cell.

    The episodes of a cell are spread round-robin over `towns`, each cell starting one town
    further, so that even a few episodes per cell visit every town.

    Episode ``k`` of cell ``c`` gets seed ``seed * 1_000_000 + c * 10_000 + k``, so adding
    towns or cells never changes the other episodes.
    """
    from .errors import InvalidParameterError

    if episodes_per_cell < 1:
        raise InvalidParameterError(
            f"invalid episodes_per_cell: got {episodes_per_cell}; expected an integer >= 1"
        )
    specs: list[Spec] = []
    for c, (target, distance) in enumerate((t, d) for t in targets for d in distances):
        for k in range(episodes_per_cell):
            town = towns[(c + k) % len(towns)]
            specs.append(
                sample_spec(town, seed * 1_000_000 + c * 10_000 + k, target, distance, **options)
            )
    return specs
