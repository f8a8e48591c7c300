"""Tables of the per-episode measures beyond SR and ATF (see the core's ``measures`` module).

* :func:`slices_table`: per (target, distance) cell, the mean distance to the target over
  tracked frames, the share of tracked frames inside the instruction's own distance band, the
  target's size in policy-frame pixels, its mean speed and its look-alikes;
* :func:`slices_sr_table`: SR and ATF, with their 95% intervals, by the target's speed bin and
  by whether it had look-alikes (in the scene, and visible at the start).

Both read a summary's ``measures``, ``by_speed``, ``by_lookalikes``,
``by_lookalikes_visible`` and ``speed_bins`` (from :func:`uavtrack.summarize`); summaries
without them (the paper's rows, runs written before the measures) are left out.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .protocol import CONSTANTS
from .specs import DISTANCES, TARGET_TYPES
from .tables import (
    TARGET_LABELS,
    Table,
    _interval_notes,
    csv_estimate,
    estimate,
    fmt_number,
    md_estimate,
    tex_escape,
    tex_estimate,
)

# The look-alike slices of slices_sr_table: (summary key, row label).
LOOKALIKE_SLICES: tuple[tuple[str, str], ...] = (
    ("by_lookalikes", "look-alikes in scene"),
    ("by_lookalikes_visible", "look-alikes visible at start"),
)
MEASURE_COLUMNS: tuple[str, ...] = (
    "mean_tracked_distance",
    "in_band_share",
    "target_px_height",
    "target_px_width",
    "target_mean_speed",
    "lookalikes",
    "lookalikes_visible_at_start",
    "with_lookalikes",
)


def _bands() -> str:
    """The instructions' bands in words: ``vehicles 0-25 / 25-35 / 35-40 m, ...``."""
    parts = []
    for t, key in (
        ("vehicles", "VEHICLE_MAX_DISTANCE_M"),
        ("pedestrians", "PEDESTRIAN_MAX_DISTANCE_M"),
    ):
        hi = [f"{x:g}" for x in CONSTANTS[key]]
        lo = ["0", *hi[:-1]]
        parts.append(f"{t} " + " / ".join(f"{a}-{b}" for a, b in zip(lo, hi, strict=True)) + " m")
    return ", ".join(parts)


def _cells(measures: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    """(target, distance, means) per cell present, in table order, then the overall row."""
    by_cell = measures.get("by_cell", {})
    out = [
        (t, d, by_cell[f"{t}/{d}"])
        for t in TARGET_TYPES
        for d in DISTANCES
        if f"{t}/{d}" in by_cell
    ]
    if measures.get("overall"):
        out.append(("all", "all", measures["overall"]))
    return out


def slices_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> Table:
    """Per cell: mean tracked distance, in-band share, target px (h x w), speed, look-alikes.

    Args:
        runs: (model name, summary) pairs; summaries without ``measures`` are skipped.
    """
    header = [
        "Model",
        "Cell",
        "Episodes",
        "Tracked ep.",
        "Distance (m)",
        "In band (%)",
        "Target px (h x w)",
        "Speed (m/s)",
        "Look-alikes (scene / visible)",
        "With look-alikes (%)",
    ]
    rows, csv_rows = [], []
    for model, summary in runs:
        measures = summary.get("measures")
        if not measures:
            continue
        for t, d, m in _cells(measures):
            cell = "All" if t == "all" else f"{TARGET_LABELS[t]} {d}"
            px = (
                "-"
                if m["target_px_height"] is None
                else f"{m['target_px_height']:.1f} x {m['target_px_width']:.1f}"
            )
            in_scene, at_start = m["lookalikes"], m["lookalikes_visible_at_start"]
            look = f"{fmt_number(in_scene, 2)} / {fmt_number(at_start, 2)}"
            rows.append(
                [
                    model,
                    cell,
                    str(m["episodes"]),
                    str(m["tracked_episodes"]),
                    fmt_number(m["mean_tracked_distance"], 1),
                    fmt_number(m["in_band_share"], 1, 100.0),
                    px,
                    fmt_number(m["target_mean_speed"], 2),
                    look,
                    fmt_number(m["with_lookalikes"], 1, 100.0),
                ]
            )
            values: list[Any] = ["" if m[k] is None else m[k] for k in MEASURE_COLUMNS]
            for k in (1, 7):  # shares as per cent
                values[k] = "" if values[k] == "" else 100.0 * values[k]
            csv_rows.append([model, t, d, m["episodes"], m["tracked_episodes"], *values])
    csv_header = [
        "model",
        "target",
        "distance",
        "episodes",
        "tracked_episodes",
        "mean_tracked_distance_m",
        "in_band_percent",
        "target_px_height",
        "target_px_width",
        "target_mean_speed_mps",
        "lookalikes",
        "lookalikes_visible_at_start",
        "with_lookalikes_percent",
    ]
    note = (
        "Means over episodes of per-episode values. Distance, in band and target px are over "
        "tracked frames (episodes without a tracked frame are left out: 'Tracked ep.'). In band: "
        f"share of tracked frames inside the instruction's own distance band ({_bands()}), "
        "whatever the protocol's tracking window; under nested windows a policy that ignores "
        "the distance word keeps tracking but leaves the band. Target px: the target's "
        "projected box, clipped to the image, in pixels of the 224x224 policy frame. Speed: "
        "the target's mean speed over the episode. Look-alikes: other actors with the target's "
        "phrase (every other actor of its type for a plain 'vehicle' / 'pedestrian'), in the "
        "scene / visible from the start pose."
    )
    return Table(
        "slices",
        "Distance, band, target size and look-alikes per cell",
        header,
        rows,
        csv_header,
        csv_rows,
        note,
    )


def _slices_of(summary: dict[str, Any], target: str) -> list[tuple[str, str, dict | None]]:
    """(kind, label, aggregate or None) of every slice of one target type, in table order."""
    out: list[tuple[str, str, dict | None]] = []
    for b in summary.get("speed_bins", {}).get(target, []):
        out.append(("speed", b, summary.get("by_speed", {}).get(f"{target}/{b}")))
    for key, label in LOOKALIKE_SLICES:
        for v in ("none", "any"):
            out.append((key, f"{label}: {v}", summary.get(key, {}).get(f"{target}/{v}")))
    return out


def slices_sr_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> Table:
    """SR (%) and ATF with 95% intervals per target type by speed bin and by look-alikes.

    Args:
        runs: (model name, summary) pairs; summaries without ``by_speed`` are skipped.
    """
    header = ["Model", "Target", "Slice", "Episodes", "SR (%)", "ATF"]
    rows, tex_rows, csv_rows = [], [], []
    counts: dict[str, set[int]] = {}
    for model, summary in runs:
        if "by_speed" not in summary:
            continue
        for t in TARGET_TYPES:
            for kind, label, agg in _slices_of(summary, t):
                shown = f"speed {label} m/s" if kind == "speed" else label
                n = agg["episodes"] if agg else 0
                sr, atf = estimate(agg, "sr"), estimate(agg, "atf")
                rows.append(
                    [model, TARGET_LABELS[t], shown, str(n), md_estimate(sr), md_estimate(atf)]
                )
                tex_rows.append(
                    [
                        tex_escape(model),
                        TARGET_LABELS[t],
                        tex_escape(shown),
                        str(n),
                        tex_estimate(sr),
                        tex_estimate(atf),
                    ]
                )
                slice_key = "speed" if kind == "speed" else kind.removeprefix("by_")
                value = label if kind == "speed" else label.rsplit(": ", 1)[1]
                csv_rows.append(
                    [model, t, slice_key, value, n, *csv_estimate(sr), *csv_estimate(atf)]
                )
                if agg:
                    counts.setdefault(model, set()).add(n)
    csv_header = [
        "model",
        "target",
        "slice",
        "value",
        "episodes",
        "sr_percent",
        "sr_percent_lo",
        "sr_percent_hi",
        "atf",
        "atf_lo",
        "atf_hi",
    ]
    md, tex = _interval_notes(counts, unit="slice") if counts else ("", "")
    edges: dict[str, list[str]] = next(
        (s["speed_bins"] for _, s in runs if s.get("speed_bins")), {}
    )
    per = "; ".join(f"{t}s {', '.join(edges[t])}" for t in TARGET_TYPES if t in edges)
    bins = (
        f"Speed bins of the target's mean speed over the episode, [lo, hi) m/s: {per}. "
        "Look-alikes: none vs at least one other actor with the target's phrase."
    )
    return Table(
        "slices_sr",
        "SR and ATF by target speed and look-alikes",
        header,
        rows,
        csv_header,
        csv_rows,
        f"{bins} {md}".strip(),
        tex_rows=tex_rows,
        tex_note=f"{tex_escape(bins)} {tex}".strip(),
    )
