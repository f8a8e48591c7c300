"""Tables laid out like the paper's: Veh. / Ped. rows, Close / Suitable / Far columns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

_LABEL = {"vehicle": "Veh.", "pedestrian": "Ped."}


def cell_table(summary: dict[str, Any], targets: Sequence[str], distances: Sequence[str]) -> str:
    """A Markdown table of ATF and SR (%) per (target, distance) cell of a summary."""
    head = (
        "| Target | "
        + " | ".join(f"{d.capitalize()} ATF | {d.capitalize()} SR (%)" for d in distances)
        + " |"
    )
    rule = "|---" * (1 + 2 * len(distances)) + "|"
    lines = [head, rule]
    cells = summary["by_cell"]
    for t in targets:
        row = [_LABEL.get(t, t)]
        for d in distances:
            c = cells.get(f"{t}/{d}")
            row += [f"{c['atf']:.2f}", f"{100 * c['sr']:.2f}"] if c else ["-", "-"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)
