"""Result tables laid out like the paper's, written as Markdown, CSV and LaTeX.

A :class:`Table` holds display cells (``"98.47 / 203.93"``, the paper's Veh. / Ped. style) and,
for CSV, one numeric row per value so that spreadsheets need no parsing.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .specs import DISTANCES, TARGET_TYPES

FORMATS: tuple[str, ...] = ("md", "csv", "tex")
PAPER_LATENCY_S = 0.0571
_LABEL = {"vehicle": "Veh.", "pedestrian": "Ped."}
_TEX_ESCAPES = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$"}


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
    """

    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    csv_header: list[str] | None = None
    csv_rows: list[list[Any]] | None = None
    note: str = ""
    groups: list[tuple[str, int]] = field(default_factory=list)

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

        def esc(text: str) -> str:
            return "".join(_TEX_ESCAPES.get(c, c) for c in text)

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
        lines += [" & ".join(esc(c) for c in r) + r" \\" for r in self.rows]
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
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


def _num(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _pair(cells: dict[str, Any], key: str, metric: str, targets: Sequence[str]) -> str:
    scale = 100.0 if metric == "sr" else 1.0
    values = []
    for t in targets:
        c = cells.get(f"{t}/{key}")
        values.append(_num(scale * c[metric]) if c else "-")
    return " / ".join(values)


def cell_header(distances: Sequence[str] = DISTANCES) -> list[str]:
    """ATF and SR (%) column names per distance."""
    return [h for d in distances for h in (f"{d.capitalize()} ATF", f"{d.capitalize()} SR (%)")]


def _targets_label(targets: Sequence[str]) -> str:
    return " / ".join(_LABEL.get(t, t) for t in targets)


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
    rows, csv_rows = [], []
    for model, summary in runs:
        cells = summary["by_cell"]
        row = [model, _targets_label(targets)]
        for d in distances:
            row += [_pair(cells, d, "atf", targets), _pair(cells, d, "sr", targets)]
        rows.append(row)
        for t in targets:
            csv_row: list[Any] = [model, t]
            for d in distances:
                c = cells.get(f"{t}/{d}")
                csv_row += [c["atf"], 100 * c["sr"], c["episodes"]] if c else ["", "", 0]
            csv_rows.append(csv_row)
    csv_header = ["model", "target"] + [
        f"{d}_{m}" for d in distances for m in ("atf", "sr_percent", "episodes")
    ]
    return Table(
        name,
        title,
        ["Model", "Target", *cell_header(distances)],
        rows,
        csv_header,
        csv_rows,
        groups=[("", 2)] + [(d.capitalize(), 2) for d in distances],
    )


def town_table(
    runs: Sequence[tuple[str, dict[str, Any]]],
    town: str,
    targets: Sequence[str] = TARGET_TYPES,
    distances: Sequence[str] = DISTANCES,
) -> Table:
    """The appendix's per-map table: a row per model, Vehicle and Pedestrian x distance."""
    header = ["Model"] + [f"{_LABEL[t]} {h}" for t in targets for h in cell_header(distances)]
    rows, csv_rows = [], []
    for model, summary in runs:
        cells = summary.get("by_town_cell", {}).get(town)
        if not cells:
            continue
        row, csv_row = [model], [model]
        for t in targets:
            for d in distances:
                c = cells.get(f"{t}/{d}")
                row += [_num(c["atf"]), _num(100 * c["sr"])] if c else ["-", "-"]
                csv_row += [c["atf"], 100 * c["sr"]] if c else ["", ""]
        rows.append(row)
        csv_rows.append(csv_row)
    csv_header = ["model"] + [
        f"{t}_{d}_{m}" for t in targets for d in distances for m in ("atf", "sr_percent")
    ]
    return Table(
        f"town_{town}",
        f"Detailed tracking performance on {town}",
        header,
        rows,
        csv_header,
        csv_rows,
        groups=[("", 1)] + [(t.capitalize(), 2 * len(distances)) for t in targets],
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
            rows.append([model, timer, *(_num(v, 3) for v in ms), count, ratio])
            csv_rows.append([model, timer, *("" if v is None else v for v in ms), count, ratio])
        if "batch" in lat:
            notes.append(
                f"{model}: batch {lat['batch']}, {lat['warmup']} warm-up steps excluded"
                + (" (fewer than the paper's 1,200 steps)" if lat["steps"] < 1200 else "")
            )
    note = (
        "inference = `session.run` (or the built-in policy's call); step = observation, "
        "inference and world step together; overhead = step - inference (the harness goal is "
        "<= 1 ms); world = the world's step (5 ticks, scoring, and a new camera frame when the "
        "policy takes images). x paper = mean inference / "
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
                    row.append(_num(sens[t][metric]["normalised"].get(group)))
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
    rows = []
    for model, summary in runs:
        groups = summary.get("by_group")
        if not groups:
            continue
        for group in ("object", "verb", "distance"):
            row, n = [model, group.capitalize()], 0
            for t in TARGET_TYPES:
                g = groups.get(f"{group}/{t}")
                row += [_num(g["atf"]), _num(100 * g["sr"])] if g else ["-", "-"]
                n += g["episodes"] if g else 0
            rows.append(row + [str(n)])
    return Table("zero_shot_groups", "Zero-shot prompts per substitution group", header, rows)
