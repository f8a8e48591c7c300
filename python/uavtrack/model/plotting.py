"""Training curves as a PNG, drawn with Pillow (no plotting library needed).

Two panels: the losses (total, L_pos, L_flow) on a log scale, and the learning rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from PIL import Image, ImageDraw, ImageFont

_INK, _GRID, _PAPER = (30, 30, 30), (215, 215, 215), (255, 255, 255)
_SERIES = {
    "loss": (30, 30, 30), "pos": (52, 101, 164), "flow": (230, 120, 30), "lr": (60, 150, 60),
    "val_loss": (200, 40, 160),
}  # fmt: skip


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


def _panel(
    draw: ImageDraw.ImageDraw,
    box: tuple[int, int, int, int],
    steps: list[float],
    series: dict[str, list[float]],
    log: bool,
    title: str,
) -> None:
    x0, y0, x1, y1 = box
    values = [v for vs in series.values() for v in vs if math.isfinite(v) and (v > 0 or not log)]
    if not values or not steps:
        return
    f = (lambda v: math.log10(v)) if log else (lambda v: v)
    lo, hi = f(min(values)), f(max(values))
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5, hi + 0.5
    s0, s1 = min(steps), max(steps) if max(steps) > min(steps) else min(steps) + 1

    def xy(s: float, v: float) -> tuple[float, float]:
        return x0 + (x1 - x0) * (s - s0) / (s1 - s0), y1 - (y1 - y0) * (f(v) - lo) / (hi - lo)

    draw.rectangle(box, outline=_GRID)
    for k in range(5):
        y = y1 - (y1 - y0) * k / 4
        v = lo + (hi - lo) * k / 4
        draw.line([(x0, y), (x1, y)], fill=_GRID)
        label = f"{10**v:.2g}" if log else f"{v:.2g}"
        draw.text((x0 - 52, y - 7), label, fill=_INK, font=_font(12))
    draw.text((x0, y0 - 22), title, fill=_INK, font=_font(15))
    draw.text((x1 - 60, y1 + 6), f"step {int(s1)}", fill=_INK, font=_font(12))
    legend_x = x0 + 140
    for name, vs in series.items():
        pts = [
            xy(s, v)
            for s, v in zip(steps, vs, strict=True)
            if math.isfinite(v) and (v > 0 or not log)
        ]
        if len(pts) > 1:
            draw.line(pts, fill=_SERIES.get(name, _INK), width=2)
        draw.text((legend_x, y0 - 22), name, fill=_SERIES.get(name, _INK), font=_font(14))
        legend_x += 75


def plot_curves(rows: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Writes a PNG of the training curves of metric rows (``metrics.csv``).

    The held-out loss, logged only every ``val_every`` steps, is drawn through its points.
    """
    img = Image.new("RGB", (900, 620), _PAPER)
    draw = ImageDraw.Draw(img)
    steps = [float(r["step"]) for r in rows]

    def col(key: str) -> list[float]:
        out = []
        for r in rows:
            try:
                out.append(float(r.get(key, "nan")))
            except (TypeError, ValueError):
                out.append(float("nan"))
        return out

    keys = ("loss", "pos", "flow", "val_loss")
    losses = {k: col(k) for k in keys if any(math.isfinite(v) for v in col(k))}
    draw.text((20, 10), title or "training", fill=_INK, font=_font(18))
    _panel(draw, (80, 70, 870, 330), steps, losses, True, "loss (log)")
    _panel(draw, (80, 400, 870, 580), steps, {"lr": col("lr")}, False, "learning rate")
    out = Path(path)
    img.save(out)
    return out
