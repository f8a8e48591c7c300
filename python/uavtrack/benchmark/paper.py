"""The paper's reported numbers, to set beside a run (``uavtrack report --paper``).

From "UAV-Track VLA: Embodied Aerial Tracking via Vision-Language-Action Models": the seen and
unseen tables, the ablation "w/o Aux Head" and the appendix's per-town tables (all transcribed
in :mod:`uavtrack.benchmark.paper_tables`), "Inference Efficiency Comparison" and "Normalized
Performance Impact of Single-Variable Prompt Substitution". They were measured in CARLA, not in this
engine's city: read them as the paper's reference points, not as scores of the same episodes.
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

from .paper_tables import (
    ABLATION,
    SEEN_MAPS,
    TOWN_MODELS,
    TOWN_TABLES,
    UNSEEN_MAPS,
    PooledRows,
    TownRow,
)
from .specs import DISTANCES, SEEN_TOWNS, TARGET_TYPES, UNSEEN_TOWNS

# tab:latency: "Inference Efficiency Comparison", mean seconds per step.
LATENCY_S: dict[str, float] = {
    "WALL-OSS": 0.4524,
    "pi0.5": 0.0857,
    "pi0": 0.0691,
    "UAV-Track VLA": 0.0571,
}
# The prompt-substitution table, UAV-Track VLA:
# group -> (veh norm. ATF, veh norm. SR, ped norm. ATF, ped norm. SR)
PROMPT_SENSITIVITY: dict[str, tuple[float, float, float, float]] = {
    "object": (1.46, 1.60, 1.04, 0.79),
    "verb": (1.30, 1.38, 2.53, 1.46),
    "distance": (1.96, 2.18, 2.39, 4.76),
}
# Pooled rows per suite: the main table's models and the ablation's "w/o Aux Head", in the
# per-town tables' row order (the main table's UAV-Track VLA row, which the ablation repeats).
_POOLED: dict[str, dict[str, PooledRows]] = {
    suite: {m: {**ABLATION[suite], **table}[m] for m in TOWN_MODELS}
    for suite, table in (("seen", SEEN_MAPS), ("unseen", UNSEEN_MAPS))
}
# The paper's towns are ours (its "Town10" is Town10HD, keyed so in TOWN_TABLES).
_SUITE_TOWNS: dict[str, tuple[str, ...]] = {"seen": SEEN_TOWNS, "unseen": UNSEEN_TOWNS}
# The paper prints no episode counts; a paper cell says 0.
_NO_EPISODES = 0


def _cell(atf: float, sr_percent: float) -> dict[str, Any]:
    return {"atf": atf, "sr": sr_percent / 100, "episodes": _NO_EPISODES}


def _pooled_cells(rows: PooledRows) -> dict[str, dict[str, Any]]:
    cells = {}
    for d, (veh_atf, ped_atf, veh_sr, ped_sr) in zip(DISTANCES, rows, strict=True):
        cells[f"vehicle/{d}"] = _cell(veh_atf, veh_sr)
        cells[f"pedestrian/{d}"] = _cell(ped_atf, ped_sr)
    return cells


def town_cells(row: TownRow) -> dict[str, dict[str, Any]]:
    """One per-town table row as a summary's cells (``"vehicle/close"`` -> ATF, SR, episodes).

    Args:
        row: (Vehicle, Pedestrian) values of :data:`uavtrack.benchmark.paper_tables.TOWN_TABLES`.
    """
    cells = {}
    for target, values in zip(TARGET_TYPES, row, strict=True):
        pairs = zip(values[0::2], values[1::2], strict=True)
        for d, (atf, sr) in zip(DISTANCES, pairs, strict=True):
            cells[f"{target}/{d}"] = _cell(atf, sr)
    return cells


def _suite_summary(suite: str, model: str, towns: Collection[str] | None) -> dict[str, Any]:
    by_town = {
        town: town_cells(TOWN_TABLES[town][model])
        for town in _SUITE_TOWNS[suite]
        if (towns is None or town in towns) and model in TOWN_TABLES[town]
    }
    return {
        "suite": suite,
        "by_cell": _pooled_cells(_POOLED[suite][model]),
        "by_town_cell": by_town,
    }


def paper_runs(
    suites: Collection[str], towns: Collection[str] | None = None
) -> list[tuple[str, dict[str, Any]]]:
    """(name, summary) pairs of the paper's models for the suites asked for.

    The seen and unseen summaries carry ``by_cell`` (the pooled table, the ablation table for
    the ``w/o Aux Head`` model) and ``by_town_cell`` (the appendix's per-town tables, laid out
    like a run's). There are also ``latency`` summaries (mean only) and, for UAV-Track VLA on
    zero-shot, ``prompt_sensitivity``.

    Args:
        suites: Suites of the runs the paper is set beside.
        towns: Towns to give per-town cells for (a report's runs' towns); None gives all.
    """
    out: list[tuple[str, dict[str, Any]]] = []
    for suite in ("seen", "unseen"):
        if suite in suites:
            out += [(f"{m} (paper)", _suite_summary(suite, m, towns)) for m in _POOLED[suite]]
    if "zero-shot" in suites:
        sens: dict[str, Any] = {
            "vehicle": {"atf": {}, "sr": {}},
            "pedestrian": {"atf": {}, "sr": {}},
        }
        for target, offset in (("vehicle", 0), ("pedestrian", 2)):
            for m, k in (("atf", 0), ("sr", 1)):
                sens[target][m] = {
                    "normalised": {g: v[offset + k] for g, v in PROMPT_SENSITIVITY.items()},
                    "towns": ["paper"],
                }
        out.append(("UAV-Track VLA (paper)", {"suite": "zero-shot", "prompt_sensitivity": sens}))
    for m, mean in LATENCY_S.items():
        out.append(
            (f"{m} (paper, latency)", {"suite": "", "latency": {"inference": {"mean_s": mean}}})
        )
    return out
