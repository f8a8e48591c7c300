"""Result tables laid out like the paper's, written as Markdown, CSV and LaTeX.

A :class:`Table` holds display cells (``"98.47 / 203.93"``, the paper's Veh. / Ped. style) and,
for CSV, one numeric row per value so that spreadsheets need no parsing.

Scores of a run carry their 95% intervals: Markdown writes ``value [lo, hi]`` (the bounds
rounded outwards to whole numbers, so the printed interval always contains the printed value),
LaTeX ``$value^{+up}_{-down}$`` and CSV numeric ``_lo`` / ``_hi`` columns. The intervals are
asymmetric (an SR of 0 out of 20 has [0, 16.1] %), so a ``±`` half-width would misstate them.
Cells without intervals (the paper's reported numbers, or summaries written before intervals
existed) print the value alone.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from .protocol import PAPER_LATENCY_S, PAPER_LATENCY_SAMPLES
from .specs import DISTANCES, TARGET_TYPES

FORMATS: tuple[str, ...] = ("md", "csv", "tex")
# The paper's short names of the target types in table cells.
TARGET_LABELS = {"vehicle": "Veh.", "pedestrian": "Ped."}
_TEX_ESCAPES = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$"}
INTERVAL_NOTE = (
    "[lo, hi]: 95% interval, Wilson score for SR and percentile bootstrap of the mean "
    "(2,000 resamples) for ATF, rounded outwards; with few episodes the ATF interval is too "
    "narrow (zero width for one)."
)
# Rounding bounds outwards must not turn 16.000000001 into 17.
_EPS = 1e-9


def tex_escape(text: str) -> str:
    """`text` with LaTeX's special characters escaped."""
    return "".join(_TEX_ESCAPES.get(c, c) for c in text)


@dataclass
class Table:
    """A titled table.

    Attributes:
        name: File stem (``"seen_overall"``).
        title: Caption.
        header: Column names of the display form.
        rows: Display cells.
        csv_header: Column names of the CSV form (defaults to `header`).
        csv_rows: Rows of the CSV form (defaults to `rows`).
        note: A line printed under the table.
        groups: Column groups (label, span) of a LaTeX header line above `header`.
        tex_rows: Cells of the LaTeX form, already LaTeX (defaults to `rows`, escaped).
        tex_note: LaTeX written under the tabular (the interval legend, say).
    """

    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str] | None = None
    csv_rows: list[list[Any]] | None = None
    note: str = ""
    groups: list[tuple[str, int]] = field(default_factory=list)
    tex_rows: list[list[str]] | None = None
    tex_note: str = ""

    def markdown(self) -> str:
        """The table in GitHub Markdown, with its title and note."""
        lines = [f"**{self.title}**", ""]
        lines.append("| " + " | ".join(self.header) + " |")
        lines.append("|" + "|".join("---" for _ in self.header) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines)

    def csv(self) -> str:
        """The table as CSV (numeric form)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.csv_header or self.header)
        w.writerows(self.csv_rows if self.csv_rows is not None else self.rows)
        return buf.getvalue()

    def latex(self) -> str:
        """The table as a booktabs ``table`` environment."""
        esc = tex_escape
        spec = "l" + "c" * (len(self.header) - 1)
        lines = [
            r"\begin{table}[htbp]",
            r"\centering",
            rf"\caption{{{esc(self.title)}}}",
            rf"\begin{{tabular}}{{{spec}}}",
            r"\toprule",
        ]
        if self.groups:
            cells = [
                rf"\multicolumn{{{n}}}{{c}}{{\textbf{{{esc(g)}}}}}" if g else ""
                for g, n in self.groups
            ]
            lines.append(" & ".join(cells) + r" \\")
        lines.append(" & ".join(rf"\textbf{{{esc(h)}}}" for h in self.header) + r" \\")
        lines.append(r"\midrule")
        body = (
            self.tex_rows if self.tex_rows is not None else [[esc(c) for c in r] for r in self.rows]
        )
        lines += [" & ".join(r) + r" \\" for r in body]
        lines += [r"\bottomrule", r"\end{tabular}"]
        if self.tex_note:
            lines += [r"\par\smallskip", rf"{{\footnotesize {self.tex_note}}}"]
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"

    def write(self, directory: Path) -> list[Path]:
        """Writes ``<name>.md``, ``.csv`` and ``.tex`` into `directory`."""
        directory.mkdir(parents=True, exist_ok=True)
        paths = []
        for ext, text in (
            ("md", self.markdown() + "\n"),
            ("csv", self.csv()),
            ("tex", self.latex()),
        ):
            path = directory / f"{self.name}.{ext}"
            path.write_text(text)
            paths.append(path)
        return paths


def fmt_number(value: float | None, digits: int = 2, scale: float = 1.0) -> str:
    """`value` times `scale` with `digits` decimals; ``-`` for None."""
    return "-" if value is None else f"{scale * value:.{digits}f}"


class Estimate(NamedTuple):
    """A score in display units (SR in %) and its 95% interval, or None for no interval."""

    value: float
    lo: float | None
    hi: float | None


def estimate(cell: dict[str, Any] | None, metric: str) -> Estimate | None:
    """`metric` ("sr" or "atf") of an aggregate with its interval; None without the cell."""
    if not cell:
        return None
    scale = 100.0 if metric == "sr" else 1.0
    ci = cell.get(f"{metric}_ci")
    if ci is None:
        return Estimate(scale * cell[metric], None, None)
    return Estimate(scale * cell[metric], scale * ci[0], scale * ci[1])


def md_estimate(e: Estimate | None) -> str:
    """``12.73 [5, 25]``: the value and its interval rounded outwards; ``-`` for none."""
    if e is None:
        return "-"
    if e.lo is None or e.hi is None:
        return fmt_number(e.value)
    return f"{fmt_number(e.value)} [{math.floor(e.lo + _EPS):.0f}, {math.ceil(e.hi - _EPS):.0f}]"


def tex_estimate(e: Estimate | None) -> str:
    """``$12.73^{+12.3}_{-7.7}$``: the distances to the bounds, rounded up to one decimal."""
    if e is None:
        return "-"
    if e.lo is None or e.hi is None:
        return fmt_number(e.value)
    up = math.ceil(10 * (e.hi - e.value) - _EPS) / 10
    down = math.ceil(10 * (e.value - e.lo) - _EPS) / 10
    return f"${e.value:.2f}^{{+{up:.1f}}}_{{-{down:.1f}}}$"


def csv_estimate(e: Estimate | None) -> list[Any]:
    """Value, lo and hi as numbers (empty strings where missing)."""
    if e is None:
        return ["", "", ""]
    return [e.value, "" if e.lo is None else e.lo, "" if e.hi is None else e.hi]


def _has_interval(cells: Sequence[dict[str, Any] | None]) -> bool:
    return any(c and "sr_ci" in c for c in cells)


def _interval_notes(
    counts: dict[str, set[int]], plain: bool = False, unit: str = "cell"
) -> tuple[str, str]:
    """The Markdown and LaTeX legends: the method, episodes per `unit`, rows without intervals.

    Args:
        counts: Per model with intervals, the episode counts of its cells.
        plain: Some rows have no intervals (the paper's reported numbers).
        unit: What a cell is, for the episode counts.
    """
    parts = [INTERVAL_NOTE]
    per = [f"{m} {min(n)}" + (f"-{max(n)}" if len(n) > 1 else "") for m, n in counts.items()]
    parts.append(f"Episodes per {unit}: " + ", ".join(per) + ".")
    if plain:
        parts.append("Rows without intervals report no episode counts (the paper's numbers).")
    md = " ".join(parts)
    return md, tex_escape(md).replace("[lo, hi]", "$^{+}_{-}$")


def _pair(
    cells: dict[str, Any], key: str, metric: str, targets: Sequence[str]
) -> list[Estimate | None]:
    return [estimate(cells.get(f"{t}/{key}"), metric) for t in targets]


def _md_pair(pair: list[Estimate | None]) -> str:
    return " / ".join(md_estimate(e) for e in pair)


def _tex_pair(pair: list[Estimate | None]) -> str:
    return " / ".join(tex_estimate(e) for e in pair)


def cell_header(distances: Sequence[str] = DISTANCES) -> list[str]:
    """ATF and SR (%) column names per distance."""
    return [h for d in distances for h in (f"{d.capitalize()} ATF", f"{d.capitalize()} SR (%)")]


def _targets_label(targets: Sequence[str]) -> str:
    return " / ".join(TARGET_LABELS.get(t, t) for t in targets)


def overall_table(
    runs: Sequence[tuple[str, dict[str, Any]]],
    name: str,
    title: str,
    targets: Sequence[str] = TARGET_TYPES,
    distances: Sequence[str] = DISTANCES,
) -> Table:
    """The paper's main table: one row per model, cells ``Veh. / Ped.`` for ATF and SR (%).

    Args:
        runs: (model name, summary) pairs; a summary has ``by_cell`` as from
            :func:`uavtrack.summarize`.
        name: File stem of the table.
        title: Its caption.
        targets: Target types, in the order of the ``Veh. / Ped.`` cells.
        distances: Distance categories, one ATF and SR column pair each.
    """
    rows, tex_rows, csv_rows = [], [], []
    counts: dict[str, set[int]] = {}
    plain = []
    for model, summary in runs:
        cells = summary["by_cell"]
        row = [model, _targets_label(targets)]
        tex_row = [tex_escape(model), tex_escape(_targets_label(targets))]
        for d in distances:
            for metric in ("atf", "sr"):
                pair = _pair(cells, d, metric, targets)
                row.append(_md_pair(pair))
                tex_row.append(_tex_pair(pair))
        rows.append(row)
        tex_rows.append(tex_row)
        shown = [cells.get(f"{t}/{d}") for t in targets for d in distances]
        if _has_interval(shown):
            counts[model] = {c["episodes"] for c in shown if c}
        else:
            plain.append(model)
        for t in targets:
            csv_row: list[Any] = [model, t]
            for d in distances:
                c = cells.get(f"{t}/{d}")
                csv_row += csv_estimate(estimate(c, "atf")) + csv_estimate(estimate(c, "sr"))
                csv_row.append(c["episodes"] if c else 0)
            csv_rows.append(csv_row)
    csv_header = ["model", "target"] + [
        f"{d}_{m}"
        for d in distances
        for m in (
            "atf",
            "atf_lo",
            "atf_hi",
            "sr_percent",
            "sr_percent_lo",
            "sr_percent_hi",
            "episodes",
        )
    ]
    note, tex_note = _interval_notes(counts, bool(plain)) if counts else ("", "")
    return Table(
        name,
        title,
        ["Model", "Target", *cell_header(distances)],
        rows,
        csv_header,
        csv_rows,
        note,
        groups=[("", 2)] + [(d.capitalize(), 2) for d in distances],
        tex_rows=tex_rows,
        tex_note=tex_note,
    )


def town_table(
    runs: Sequence[tuple[str, dict[str, Any]]],
    town: str,
    targets: Sequence[str] = TARGET_TYPES,
    distances: Sequence[str] = DISTANCES,
) -> Table:
    """The appendix's per-map table: a row per model, Vehicle and Pedestrian x distance."""
    header = ["Model"] + [
        f"{TARGET_LABELS[t]} {h}" for t in targets for h in cell_header(distances)
    ]
    rows, tex_rows, csv_rows = [], [], []
    counts: dict[str, set[int]] = {}
    for model, summary in runs:
        cells = summary.get("by_town_cell", {}).get(town)
        if not cells:
            continue
        row, tex_row, csv_row = [model], [tex_escape(model)], [model]
        for t in targets:
            for d in distances:
                c = cells.get(f"{t}/{d}")
                for metric in ("atf", "sr"):
                    e = estimate(c, metric)
                    row.append(md_estimate(e))
                    tex_row.append(tex_estimate(e))
                    csv_row += csv_estimate(e)
        rows.append(row)
        tex_rows.append(tex_row)
        csv_rows.append(csv_row)
        if _has_interval(list(cells.values())):
            counts[model] = {c["episodes"] for c in cells.values()}
    csv_header = ["model"] + [
        f"{t}_{d}_{m}{b}"
        for t in targets
        for d in distances
        for m in ("atf", "sr_percent")
        for b in ("", "_lo", "_hi")
    ]
    note, tex_note = _interval_notes(counts) if counts else ("", "")
    return Table(
        f"town_{town}",
        f"Detailed tracking performance on {town}",
        header,
        rows,
        csv_header,
        csv_rows,
        note,
        groups=[("", 1)] + [(t.capitalize(), 2 * len(distances)) for t in targets],
        tex_rows=tex_rows,
        tex_note=tex_note,
    )


def latency_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> Table:
    """Per-step latency: ``session.run`` and the whole step, against the paper's 0.0571 s."""
    header = ["Model", "Timer", "Mean (ms)", "p50", "p95", "p99", "Max", "Steps", "x paper"]
    rows, csv_rows, notes = [], [], []
    for model, summary in runs:
        lat = summary.get("latency") or {}
        for timer in ("inference", "step", "overhead", "world"):
            s = lat.get(timer)
            if not s:
                continue
            ratio = f"{s['mean_s'] / PAPER_LATENCY_S:.3g}" if timer == "inference" else ""
            keys = ("mean_s", "p50_s", "p95_s", "p99_s", "max_s")
            ms = [1e3 * s[k] if k in s else None for k in keys]
            count = str(s["count"]) if "count" in s else "-"
            rows.append([model, timer, *(fmt_number(v, 3) for v in ms), count, ratio])
            csv_rows.append([model, timer, *("" if v is None else v for v in ms), count, ratio])
        if "batch" in lat:
            notes.append(
                f"{model}: batch {lat['batch']}, {lat['warmup']} warm-up steps excluded"
                + (
                    f" (fewer than the paper's {PAPER_LATENCY_SAMPLES:,} steps)"
                    if lat["steps"] < PAPER_LATENCY_SAMPLES
                    else ""
                )
            )
    note = (
        "inference = `session.run` (or the built-in policy's call); step = observation, "
        "inference and world step together; overhead = step - inference: the inputs' assembly "
        "and the world's step (the harness goal is <= 1 ms); world = the world's step alone "
        "(5 ticks, scoring, and a new camera frame when the policy takes images). "
        "x paper = mean inference / "
        f"{PAPER_LATENCY_S} s. " + "; ".join(notes)
    )
    csv_header = [
        "model",
        "timer",
        "mean_ms",
        "p50_ms",
        "p95_ms",
        "p99_ms",
        "max_ms",
        "steps",
        "x_paper",
    ]
    return Table("latency", "Inference efficiency", header, rows, csv_header, csv_rows, note)


def prompt_sensitivity_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> Table:
    """Normalised ATF and SR per substituted component (intra-map normalisation)."""
    header = [
        "Model",
        "Substituted component",
        "Veh. Norm. ATF",
        "Veh. Norm. SR",
        "Ped. Norm. ATF",
        "Ped. Norm. SR",
    ]
    rows, notes = [], []
    for model, summary in runs:
        sens = summary.get("prompt_sensitivity")
        if not sens:
            continue
        for group in ("object", "verb", "distance"):
            row = [model, group.capitalize()]
            for t in TARGET_TYPES:
                for metric in ("atf", "sr"):
                    row.append(fmt_number(sens[t][metric]["normalised"].get(group)))
            rows.append(row)
        used = ", ".join(
            "/".join(str(len(sens[t][m]["towns"])) for m in ("atf", "sr")) for t in TARGET_TYPES
        )
        notes.append(f"{model}: {used}")
    note = (
        "Per town, the lowest of the three groups = 1.0 and the others are scaled to it, then "
        "averaged over towns; a town whose lowest value is 0 cannot be normalised and is left "
        "out of that column. Towns normalised (Veh. ATF/SR, Ped. ATF/SR): " + "; ".join(notes)
    )
    return Table(
        "prompt_sensitivity",
        "Normalised impact of single-variable prompt substitution",
        header,
        rows,
        note=note,
    )


def zero_shot_group_table(runs: Sequence[tuple[str, dict[str, Any]]]) -> Table:
    """Raw ATF and SR (%) per zero-shot substitution group and target type."""
    header = ["Model", "Group", "Veh. ATF", "Veh. SR (%)", "Ped. ATF", "Ped. SR (%)", "Episodes"]
    rows, tex_rows, csv_rows = [], [], []
    counts: dict[str, set[int]] = {}
    for model, summary in runs:
        groups = summary.get("by_group")
        if not groups:
            continue
        for group in ("object", "verb", "distance"):
            row, n = [model, group.capitalize()], 0
            tex_row = [tex_escape(model), group.capitalize()]
            csv_row: list[Any] = [model, group]
            for t in TARGET_TYPES:
                g = groups.get(f"{group}/{t}")
                for metric in ("atf", "sr"):
                    e = estimate(g, metric)
                    row.append(md_estimate(e))
                    tex_row.append(tex_estimate(e))
                    csv_row += csv_estimate(e)
                n += g["episodes"] if g else 0
            rows.append(row + [str(n)])
            tex_rows.append(tex_row + [str(n)])
            csv_rows.append(csv_row + [n])
        if _has_interval(list(groups.values())):
            counts[model] = {g["episodes"] for g in groups.values()}
    csv_header = ["model", "group"] + [
        f"{t}_{m}{b}"
        for t in TARGET_TYPES
        for m in ("atf", "sr_percent")
        for b in ("", "_lo", "_hi")
    ]
    note, tex_note = _interval_notes(counts, unit="group and target") if counts else ("", "")
    return Table(
        "zero_shot_groups",
        "Zero-shot prompts per substitution group",
        header,
        rows,
        csv_header + ["episodes"],
        csv_rows,
        note,
        tex_rows=tex_rows,
        tex_note=tex_note,
    )
