"""Paired comparisons: two runs' scores on the same episodes, episode by episode.

Two models evaluated on one suite fly the same episodes (the same keys, so the same starts,
targets and weather). Their difference in ATF is then best read per episode: a hard start is
hard for both, and the pairing removes that spread from the interval. :func:`paired_table`
compares each run with the first run of its suite on the episodes both finished: the mean
difference in tracked steps and in success (percentage points) with 95% percentile bootstrap
intervals (the core's, with the ATF intervals' resamples and seed), and how many episodes each
run tracked longer.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .. import _core
from .tables import Table, tex_escape

HEADER = [
    "Model",
    "Baseline",
    "Suite",
    "Episodes",
    "ATF (baseline)",
    "ATF",
    "ATF difference",
    "SR (baseline, %)",
    "SR (%)",
    "SR difference (points)",
    "Longer / level / shorter",
]


def _signed(value: float, lo: float, hi: float, scale: float = 1.0) -> str:
    """``+3.5 [-4.5, +11.7]``."""
    return f"{scale * value:+.1f} [{scale * lo:+.1f}, {scale * hi:+.1f}]"


def _pair(
    baseline: dict[str, dict[str, Any]], other: dict[str, dict[str, Any]]
) -> dict[str, Any] | None:
    """The paired figures of two runs' episodes (by key) on the keys both have."""
    keys = [k for k in baseline if k in other]
    if not keys:
        return None
    steps = [[int(run[k]["tracked_steps"]) for k in keys] for run in (baseline, other)]
    wins = [[int(bool(run[k]["success"])) for k in keys] for run in (baseline, other)]
    n = len(keys)
    diffs = [b - a for a, b in zip(*steps, strict=True)]
    return {
        "episodes": n,
        "atf": [sum(s) / n for s in steps],
        "sr": [sum(w) / n for w in wins],
        "atf_difference": sum(diffs) / n,
        "atf_difference_ci": _core.paired_difference_interval(*steps),
        "sr_difference": (sum(wins[1]) - sum(wins[0])) / n,
        "sr_difference_ci": _core.paired_difference_interval(*wins),
        "longer": sum(d > 0 for d in diffs),
        "level": sum(d == 0 for d in diffs),
        "shorter": sum(d < 0 for d in diffs),
    }


def paired_table(runs: Sequence[tuple[str, str, list[dict[str, Any]]]]) -> Table | None:
    """Each run against the first run of its suite, on the episodes both finished.

    Args:
        runs: (model name, suite, episode lines) per run, in report order.

    Returns:
        The table, or None when no suite has two runs with episodes in common.
    """
    rows, csv_rows = [], []
    firsts: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {}
    for model, suite, episodes in runs:
        by_key = {e["key"]: e for e in episodes}
        if suite not in firsts:
            firsts[suite] = (model, by_key)
            continue
        base_model, base = firsts[suite]
        p = _pair(base, by_key)
        if p is None:
            continue
        atf_lo, atf_hi = p["atf_difference_ci"]
        sr_lo, sr_hi = p["sr_difference_ci"]
        cells = [
            model,
            base_model,
            suite,
            str(p["episodes"]),
            f"{p['atf'][0]:.2f}",
            f"{p['atf'][1]:.2f}",
            _signed(p["atf_difference"], atf_lo, atf_hi),
            f"{100 * p['sr'][0]:.1f}",
            f"{100 * p['sr'][1]:.1f}",
            _signed(p["sr_difference"], sr_lo, sr_hi, 100.0),
            f"{p['longer']} / {p['level']} / {p['shorter']}",
        ]
        rows.append(cells)
        csv_rows.append(
            [
                model,
                base_model,
                suite,
                p["episodes"],
                *p["atf"],
                p["atf_difference"],
                atf_lo,
                atf_hi,
                *(100 * v for v in p["sr"]),
                100 * p["sr_difference"],
                100 * sr_lo,
                100 * sr_hi,
                p["longer"],
                p["level"],
                p["shorter"],
            ]
        )
    if not rows:
        return None
    csv_header = [
        "model",
        "baseline",
        "suite",
        "episodes",
        "atf_baseline",
        "atf",
        "atf_difference",
        "atf_difference_lo",
        "atf_difference_hi",
        "sr_baseline_percent",
        "sr_percent",
        "sr_difference_points",
        "sr_difference_lo",
        "sr_difference_hi",
        "longer",
        "level",
        "shorter",
    ]
    note = (
        "Each run against the first run of its suite in the report, on the episodes both "
        "finished (the same keys: the same starts, targets and weather). Differences are "
        "model minus baseline, per episode, averaged; 95% percentile bootstrap intervals of "
        "the mean difference (2,000 resamples, the ATF intervals' fixed seed). Longer / level / "
        "shorter: episodes the model tracked for more, as many, fewer steps than the baseline."
    )
    return Table(
        "paired",
        "Paired differences on the same episodes",
        HEADER,
        rows,
        csv_header,
        csv_rows,
        note,
        tex_note=tex_escape(note),  # the rows' LaTeX is their escaped text (Table's default)
    )
