"""Pictures of a run, drawn with Pillow (no plotting library needed).

* :func:`cell_chart`: SR and ATF per (target, distance) cell, one bar group per distance, with
  the 95% intervals as error bars;
* :func:`latency_histogram`: the distribution of step and ``session.run`` times;
* :func:`perception_curve`: SR against the pose noise of the servo baseline, with other
  policies' SR as reference lines;
* :class:`EpisodeVideo`: an animated GIF of an episode as the policy saw it, with the step,
  whether it was tracked and the distance written on each frame, and the target's projected
  box outlined (a target at 40 m is a few pixels of the 224x224 frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .protocol import HORIZON_STEPS
from .specs import DISTANCES, TARGET_TYPES

_COLORS = {"vehicle": (52, 101, 164), "pedestrian": (230, 120, 30)}
_INK, _GRID, _PAPER = (30, 30, 30), (215, 215, 215), (255, 255, 255)
# The target's outline in videos: magenta, which the towns' paints and clothes never are.
OUTLINE_COLOR = (255, 0, 255)
# The outline runs this many pixels outside the box, so that it never hides a tiny target.
OUTLINE_MARGIN = 2
HEADER_PX = 20


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


def _panel(
    draw: ImageDraw.ImageDraw,
    box: tuple[int, int, int, int],
    title: str,
    top: float,
    values: dict[tuple[str, str], float],
    fmt: str,
    intervals: dict[tuple[str, str], tuple[float, float]] | None = None,
) -> None:
    """One bar panel: a group per distance, a bar per target type, an error bar per interval."""
    x0, y0, x1, y1 = box

    def y_of(value: float) -> float:
        return y1 - (y1 - y0) * min(max(value, 0.0) / top, 1.0)

    draw.text((x0 - 44, y0 - 48), title, fill=_INK, font=_font(16))
    for k in range(5):
        y = y1 - (y1 - y0) * k / 4
        draw.line([(x0, y), (x1, y)], fill=_GRID)
        draw.text((x0 - 44, y - 7), fmt.format(top * k / 4), fill=_INK, font=_font(12))
    group = (x1 - x0) / len(DISTANCES)
    width = group / (len(TARGET_TYPES) + 1)
    for g, d in enumerate(DISTANCES):
        gx = x0 + g * group + width / 2
        for t, target in enumerate(TARGET_TYPES):
            v = values.get((target, d))
            if v is None:
                continue
            bx = gx + t * width
            by = y_of(v)
            draw.rectangle([bx, by, bx + width * 0.9, y1], fill=_COLORS[target])
            label_y = by
            ci = (intervals or {}).get((target, d))
            if ci is not None:
                cx, lo, hi = bx + width * 0.45, y_of(ci[0]), y_of(ci[1])
                draw.line([(cx, lo), (cx, hi)], fill=_INK, width=2)
                for y in (lo, hi):
                    draw.line([(cx - 6, y), (cx + 6, y)], fill=_INK, width=2)
                label_y = min(by, hi)
            draw.text((bx, label_y - 15), fmt.format(v), fill=_INK, font=_font(11))
        draw.text((gx + width / 2, y1 + 6), d, fill=_INK, font=_font(13))


def cell_chart(summary: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """Writes a PNG of SR (%) and ATF per (target, distance) cell of a summary.

    Cells that carry 95% intervals (``sr_ci``, ``atf_ci``) get them as error bars.
    """
    img = Image.new("RGB", (900, 440), _PAPER)
    draw = ImageDraw.Draw(img)
    cells = summary.get("by_cell", {})
    sr = {tuple(k.split("/")): 100 * c["sr"] for k, c in cells.items()}
    atf = {tuple(k.split("/")): c["atf"] for k, c in cells.items()}
    sr_ci = {
        tuple(k.split("/")): (100 * c["sr_ci"][0], 100 * c["sr_ci"][1])
        for k, c in cells.items()
        if "sr_ci" in c
    }
    atf_ci = {tuple(k.split("/")): tuple(c["atf_ci"]) for k, c in cells.items() if "atf_ci" in c}
    horizon = float((summary.get("protocol") or {}).get("horizon", HORIZON_STEPS))
    draw.text((20, 12), title, fill=_INK, font=_font(18))
    _panel(draw, (70, 110, 430, 380), "Success rate (%)", 100.0, sr, "{:.0f}", sr_ci)
    _panel(draw, (520, 110, 880, 380), "Average tracked frames", horizon, atf, "{:.0f}", atf_ci)
    if sr_ci:
        draw.text((20, 36), "error bars: 95% intervals", fill=_INK, font=_font(12))
    for t, target in enumerate(TARGET_TYPES):
        x = 300 + 160 * t
        draw.rectangle([x, 412, x + 14, 426], fill=_COLORS[target])
        draw.text((x + 20, 411), target, fill=_INK, font=_font(13))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out)
    return out


def latency_histogram(timings: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Writes a PNG histogram of per-step times (whole step and inference), warm-up excluded."""

    def gather(timer: str) -> np.ndarray:
        parts = [np.asarray(t[f"{timer}_ns"][t.get("warmup_steps", 0) :]) for t in timings]
        return np.concatenate(parts) * 1e-6 if parts else np.zeros(0)

    step, inference = gather("step"), gather("inference")
    img = Image.new("RGB", (900, 380), _PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((20, 12), title or "Per-step latency (ms)", fill=_INK, font=_font(18))
    if step.size:
        hi = float(np.percentile(step, 99.5)) or 1.0
        bins = np.linspace(0.0, hi, 61)
        x0, y0, x1, y1 = 60, 60, 880, 320
        counts = {
            n: np.histogram(np.minimum(v, hi), bins)[0]
            for n, v in (("step", step), ("inference", inference))
        }
        top = max(int(c.max()) for c in counts.values()) or 1
        colors = {"step": (52, 101, 164), "inference": (230, 120, 30)}
        w = (x1 - x0) / (len(bins) - 1)
        for name, c in counts.items():
            for i, n in enumerate(c):
                h = (y1 - y0) * n / top
                draw.rectangle([x0 + i * w, y1 - h, x0 + (i + 0.8) * w, y1], outline=colors[name])
        for k in range(6):
            x = x0 + (x1 - x0) * k / 5
            draw.text((x - 10, y1 + 8), f"{hi * k / 5:.2f}", fill=_INK, font=_font(12))
        for j, name in enumerate(counts):
            draw.rectangle([600 + 130 * j, 20, 614 + 130 * j, 34], fill=colors[name])
            draw.text((620 + 130 * j, 19), name, fill=_INK, font=_font(13))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out)
    return out


def perception_curve(
    curves: dict[str, Sequence[tuple[float, float, tuple[float, float]]]],
    references: dict[str, float],
    path: str | Path,
    title: str = "",
) -> Path:
    """Writes a PNG of SR (%) against the servo's pose noise (m), one line per curve.

    Args:
        curves: Label -> points ``(sigma, sr, (lo, hi))``, SR and its interval as fractions.
        references: Label -> SR (a fraction) of another policy, drawn as a horizontal line.
        path: The PNG to write.
        title: Written above the plot.
    """
    img = Image.new("RGB", (900, 480), _PAPER)
    draw = ImageDraw.Draw(img)
    draw.text((20, 12), title, fill=_INK, font=_font(18))
    x0, y0, x1, y1 = 70, 60, 640, 420
    top = max((s for pts in curves.values() for s, _, _ in pts), default=1.0) or 1.0

    def at(sigma: float, sr: float) -> tuple[float, float]:
        return x0 + (x1 - x0) * sigma / top, y1 - (y1 - y0) * min(max(sr, 0.0), 1.0)

    for k in range(6):
        y = y1 - (y1 - y0) * k / 5
        draw.line([(x0, y), (x1, y)], fill=_GRID)
        draw.text((x0 - 40, y - 7), f"{20 * k}%", fill=_INK, font=_font(12))
        x = x0 + (x1 - x0) * k / 5
        draw.text((x - 10, y1 + 8), f"{top * k / 5:g}", fill=_INK, font=_font(12))
    draw.text((x0 + 150, y1 + 30), "pose noise sigma (m, per step)", fill=_INK, font=_font(13))
    palette = [
        (30, 30, 30), *_COLORS.values(), (130, 130, 130), (120, 170, 220), (240, 180, 120),
        (60, 150, 60), (200, 40, 160),
    ]  # fmt: skip
    legend = 60
    for i, (label, pts) in enumerate(curves.items()):
        color = palette[i % len(palette)]
        xy = [at(s, sr) for s, sr, _ in pts]
        if len(xy) > 1:
            draw.line(xy, fill=color, width=3)
        for (s, _, (lo, hi)), (x, y) in zip(pts, xy, strict=True):
            draw.line([at(s, lo), at(s, hi)], fill=color, width=1)
            draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=color)
        draw.line([(660, legend + 7), (690, legend + 7)], fill=color, width=3)
        draw.text((696, legend), label, fill=_INK, font=_font(13))
        legend += 22
    for i, (label, sr) in enumerate(references.items()):
        color = palette[(i + len(curves)) % len(palette)]
        y = at(0.0, sr)[1]
        for x in range(x0, x1, 12):  # dashed
            draw.line([(x, y), (min(x + 6, x1), y)], fill=color, width=2)
        draw.line([(660, legend + 7), (690, legend + 7)], fill=color, width=1)
        draw.text((696, legend), f"{label} ({100 * sr:.0f}%)", fill=_INK, font=_font(13))
        legend += 22
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.save(out)
    return out


def outline_box(
    bbox: Sequence[float], shape: tuple[int, ...], top: int = 0
) -> tuple[int, int, int, int] | None:
    """The outline rectangle of a policy-frame box on a frame `shape` pasted `top` rows down.

    The box (x0, y0, x1, y1) is grown by :data:`OUTLINE_MARGIN` pixels and clipped to the
    frame; None if nothing of it is left.
    """
    h, w = shape[0], shape[1]
    x0 = max(0, int(np.floor(bbox[0])) - OUTLINE_MARGIN)
    y0 = max(0, int(np.floor(bbox[1])) - OUTLINE_MARGIN)
    x1 = min(w - 1, int(np.ceil(bbox[2])) + OUTLINE_MARGIN)
    y1 = min(h - 1, int(np.ceil(bbox[3])) + OUTLINE_MARGIN)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0 + top, x1, y1 + top


def _quantize_keeping(img: Image.Image, color: tuple[int, int, int]) -> Image.Image:
    """`img` in 128 colours (median cut) with the pixels of `color` kept exactly `color`.

    Median cut alone may merge a thin outline's few pixels into a neighbouring colour.
    """
    q = img.quantize(colors=127, method=Image.Quantize.MEDIANCUT)
    palette = (q.getpalette() or [])[: 3 * 127]
    palette += [0] * (3 * 127 - len(palette)) + list(color)
    q.putpalette(palette)
    mask = np.all(np.asarray(img) == color, axis=-1).astype(np.uint8) * 255
    q.paste(127, mask=Image.fromarray(mask))
    return q


class EpisodeVideo:
    """Collects an episode's camera frames and writes them as an animated GIF.

    Args:
        instruction: Written above the frames.
        fps: Playback rate; the policy runs at 5 Hz, so 10 plays twice as fast.
        outline: Outline the target's projected box (the step's ``bbox_policy``) in
            :data:`OUTLINE_COLOR`.
    """

    def __init__(self, instruction: str, fps: float = 10.0, outline: bool = True) -> None:
        self.instruction = instruction
        self.fps = fps
        self.outline = outline
        self.frames: list[Image.Image] = []

    def add(self, frame: np.ndarray, step: int, out: dict[str, Any]) -> None:
        """Adds one 224x224 frame with the step's score written under it."""
        img = Image.new("RGB", (frame.shape[1], frame.shape[0] + 2 * HEADER_PX), (0, 0, 0))
        img.paste(Image.fromarray(frame), (0, HEADER_PX))
        draw = ImageDraw.Draw(img)
        bbox = out.get("bbox_policy")
        rect = outline_box(bbox, frame.shape, HEADER_PX) if self.outline and bbox else None
        if rect is not None:
            draw.rectangle(rect, outline=OUTLINE_COLOR, width=1)
        draw.text((4, 3), self.instruction, fill=(255, 255, 255), font=_font(10))
        tracked = bool(out.get("tracked"))
        word = "tracked" if tracked else "lost"
        status = f"step {step}  {word}  {float(out.get('distance', 0)):.1f} m"
        draw.text(
            (4, frame.shape[0] + 23),
            status,
            fill=(120, 230, 120) if tracked else (240, 90, 90),
            font=_font(12),
        )
        self.frames.append(_quantize_keeping(img, OUTLINE_COLOR))

    def save(self, path: str | Path) -> Path:
        """Writes the GIF (nothing if no frame was added)."""
        out = Path(path)
        if not self.frames:
            return out
        out.parent.mkdir(parents=True, exist_ok=True)
        self.frames[0].save(
            out, save_all=True, append_images=self.frames[1:], duration=int(1000 / self.fps), loop=0
        )
        return out
