"""Closed-loop runs of the built-in policies and the SR / ATF summary (both in Rust)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .. import _core
from ..checks import THREADS_MAX, check_int
from ..errors import InvalidParameterError
from .specs import Spec, spec_to_json

BUILTIN_POLICIES: tuple[str, ...] = ("expert", "perturbed", "wander", "hover")


def run_builtin(
    specs: Sequence[Spec | str], policy: str = "expert", *, threads: int = 0
) -> list[dict[str, Any]]:
    """Runs each episode to its end with a built-in policy, in parallel in Rust.

    Args:
        specs: Episode specs (dicts or JSON).
        policy: ``"expert"`` (privileged, clean), ``"perturbed"`` (the data-collection mode),
            ``"wander"`` (ours: the expert holding a drifting offset) or ``"hover"`` (zero
            actions).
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
    return _core.run_builtin(texts, policy, threads)


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """SR and ATF overall and per town, target type, distance, cell, town x cell and group.

    One aggregation, in the core (``uavtrack_core::summary``); each result crosses into Rust
    once and the summary comes back as Python objects.

    Each group is ``{"episodes", "successes", "collisions", "sr", "sr_ci", "atf", "atf_ci"}``;
    SR and its interval are fractions. ``sr_ci`` is the 95% Wilson score interval, ``atf_ci``
    the 95% percentile bootstrap interval of the mean (2,000 resamples, fixed seed, so the same
    episodes always give the same interval); ``intervals`` describes both. ``by_town_cell`` is
    keyed by town, then ``"target/distance"``.

    Results with a zero-shot ``group`` also give ``by_group`` (``"group/target"``) and
    ``prompt_sensitivity`` (the paper's intra-map normalisation: per town and target type the
    lowest group's ATF, and SR, is 1.0 and the others are divided by it, then averaged over the
    towns; a town missing a group or whose lowest value is 0 is skipped).

    Also: ``measures`` (``overall`` and ``by_cell``: the means of the per-episode measures,
    each over the episodes that have it), ``by_speed`` (``"target/bin"``; the bins per target
    type in ``speed_bins``), ``by_lookalikes`` and ``by_lookalikes_visible``
    (``"target/none"``, ``"target/any"``).

    Raises:
        InvalidParameterError: `results` is not a list of result dicts.
        SpecError: a result lacks a field the core needs (the result's position named).
    """
    if isinstance(results, (str, dict)):
        raise InvalidParameterError("summarize needs a list of episode results (dicts)")
    return _core.summarize(list(results))
