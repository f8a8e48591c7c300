"""Closed-loop runs of the built-in policies and SR / ATF aggregation (both in Rust)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

from . import _core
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
        steps, tracked_steps, success, termination, collision, invalid_controls.
    """
    texts = [spec_to_json(s) for s in specs]
    return [json.loads(r) for r in _core.run_builtin(texts, policy, threads)]


def summarize(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """SR and ATF overall and per town, target type, distance and (target, distance) cell.

    Each group is ``{"episodes", "successes", "collisions", "sr", "atf"}``; SR is a fraction.
    """
    return json.loads(_core.summarize([json.dumps(r) for r in results]))
