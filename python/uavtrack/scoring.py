"""Closed-loop runs of the built-in policies and SR / ATF aggregation (both in Rust)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

from . import _core
from .checks import THREADS_MAX, check_int
from .errors import InvalidParameterError
from .specs import Spec, spec_to_json

BUILTIN_POLICIES: tuple[str, ...] = ("expert", "perturbed", "hover")


def run_builtin(
    specs: Sequence[Spec | str], policy: str = "expert", *, threads: int = 0
) -> list[dict[str, Any]]:
    """Runs each episode to its end with a built-in policy, in parallel in Rust.

    Args:
        specs: Episode specs (dicts or JSON).
        policy: ``"expert"`` (privileged, clean), ``"perturbed"`` (the data-collection mode)
            or ``"hover"`` (zero actions).
        threads: Worker threads; 0 uses all cores. Results do not depend on it.

    Returns:
        One result dict per spec, in order: town, seed, target_type, distance, instruction,
        steps, tracked_steps, success, termination, collision, contact_steps,
        invalid_controls and the measures (mean_tracked_distance, in_band_share,
        target_px_height, target_px_width, target_mean_speed, lookalikes,
        lookalikes_visible_at_start; the tracked-frame ones None without a tracked step).
    """
    threads = check_int("threads", threads, 0, THREADS_MAX)
    if isinstance(specs, (str, dict)):
        raise InvalidParameterError("run_builtin needs a list of specs (dicts or JSON)")
    texts = [spec_to_json(s) for s in specs]
    return [json.loads(r) for r in _core.run_builtin(texts, policy, threads)]


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """SR and ATF overall and per town, target type, distance and (target, distance) cell.

    Each group is ``{"episodes", "successes", "collisions", "sr", "sr_ci", "atf", "atf_ci"}``;
    SR and its interval are fractions. ``sr_ci`` is the 95% Wilson score interval, ``atf_ci``
    the 95% percentile bootstrap interval of the mean (2,000 resamples, fixed seed, so the same
    episodes always give the same interval); ``intervals`` describes both.

    Also: ``measures`` (``overall`` and ``by_cell``: the means of the per-episode measures,
    each over the episodes that have it), ``by_speed`` (``"target/bin"``; the bins per target
    type in ``speed_bins``), ``by_lookalikes`` and ``by_lookalikes_visible``
    (``"target/none"``, ``"target/any"``).
    """
    return json.loads(_core.summarize([json.dumps(r) for r in results]))


def aggregate_groups(
    episodes: Sequence[dict[str, Any]], key: Callable[[dict[str, Any]], str]
) -> dict[str, dict[str, Any]]:
    """SR and ATF with their 95% intervals per group of episodes, as :func:`summarize` gives them.

    Args:
        episodes: Dicts with at least ``success``, ``tracked_steps`` and ``collision``.
        key: The group of an episode.

    Returns:
        ``{group: aggregate}`` in sorted group order, one entry per group that has episodes.
    """
    return json.loads(
        _core.aggregate_groups(
            [key(e) for e in episodes],
            [bool(e["success"]) for e in episodes],
            [int(e["tracked_steps"]) for e in episodes],
            [bool(e["collision"]) for e in episodes],
        )
    )
