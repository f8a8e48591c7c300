"""Episode specs: sampling, validation and deterministic grids of episodes."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .. import _core
from ..checks import SEED_MAX, check_int, check_names
from .protocol import resolve_protocol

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
    protocol: str | Mapping[str, Any] | None = None,
    phrase: str | None = None,
    **overrides: Any,
) -> Spec:
    """Samples one episode: target, instruction, start pose and weather, deterministic in `seed`.

    Args:
        town: One of :data:`ALL_TOWNS`.
        seed: Episode seed; the same seed gives the same episode bit for bit.
        target_type: ``"vehicle"`` or ``"pedestrian"``.
        distance: ``"close"``, ``"suitable"`` or ``"far"``.
        protocol: A preset name (``"default"``, ``"strict"``) or a protocol dict; the spec
            records it (see :mod:`uavtrack.benchmark.protocol`).
        phrase: Ask for a target with this attribute phrase (a seen phrase, for example
            ``"red bicycle"``; a plain ``"vehicle"`` or ``"pedestrian"`` takes any actor of
            the type). An episode without such an actor is a :class:`SamplingError`.
        **overrides: Protocol readings changed on top of `protocol` (``horizon``,
            ``tolerance``, ``d_min``, ``fov``, ``generic_phrase``, ...).

    Returns:
        The spec as a JSON-compatible dict.

    Raises:
        UnknownTownError: `town` is not a known town.
        InvalidParameterError: another argument is out of range.
        SamplingError: no valid start pose (or no actor with `phrase`) could be found.
    """
    seed = check_int("seed", seed, 0, SEED_MAX)
    resolved = resolve_protocol(protocol, **overrides)
    text = _core.sample_spec(
        town, seed, target_type, distance, protocol=json.dumps(resolved), phrase=phrase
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
    from ..errors import UnknownTownError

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


def standard_cells() -> list[dict[str, Any]]:
    """The six (target type, distance) cells of the paper's tables, vehicles first (the core's)."""
    return json.loads(_core.standard_cells())


def grid_episodes(
    suite: str,
    towns: Sequence[str],
    cells: Sequence[Mapping[str, Any]],
    episodes_per_cell: int,
    seed: int = 0,
    protocol: Mapping[str, Any] | None = None,
    *,
    keep_towns: Sequence[str] | None = None,
    keep_cells: Sequence[int] | None = None,
) -> list[dict[str, Any]]:
    """The core's grid of a suite: ``{key, town, cell, index, spec}`` per episode, in order.

    An episode is defined by (suite, town, cell, index, seed) alone, so `keep_towns` and
    `keep_cells` select a subset of exactly the same episodes (see ``suite.rs`` in the core).
    """
    episodes_per_cell = check_int("episodes_per_cell", episodes_per_cell, 1, 100_000)
    seed = check_int("seed", seed, 0, SEED_MAX)
    text = _core.build_suite(
        suite,
        list(towns),
        json.dumps(list(cells)),
        episodes_per_cell,
        seed,
        json.dumps(resolve_protocol(protocol)),
        None if keep_towns is None else list(keep_towns),
        None if keep_cells is None else list(keep_cells),
    )
    return json.loads(text)


def episode_grid(
    towns: Sequence[str],
    targets: Sequence[str] = TARGET_TYPES,
    distances: Sequence[str] = DISTANCES,
    episodes_per_cell: int = 20,
    seed: int = 0,
    *,
    suite: str = "grid",
    protocol: str | Mapping[str, Any] | None = None,
    **overrides: Any,
) -> list[Spec]:
    """A deterministic list of episodes, `episodes_per_cell` per (target, distance) cell.

    The episodes of a cell are spread round-robin over `towns`, each cell starting one town
    further, so that even a few episodes per cell visit every town. `targets` and `distances`
    select cells of the full grid without changing its episodes; the seen and unseen suites
    are this grid with ``suite="seen"`` / ``"unseen"`` over their towns.
    """
    targets = check_names("targets", targets, TARGET_TYPES)
    distances = check_names("distances", distances, DISTANCES)
    cells = standard_cells()
    keep = [
        i for i, c in enumerate(cells) if c["target_type"] in targets and c["distance"] in distances
    ]
    resolved = resolve_protocol(protocol, **overrides)
    episodes = grid_episodes(
        suite, resolve_towns(list(towns)), cells, episodes_per_cell, seed, resolved, keep_cells=keep
    )
    return [e["spec"] for e in episodes]
