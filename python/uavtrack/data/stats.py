"""Per-episode feature statistics, computed as LeRobot v2.1 computes them.

Every feature gets ``min``, ``max``, ``mean``, ``std`` (over the episode's frames) and
``count``. Images are sampled (LeRobot's ``sample_indices``: about ``T ** 0.75`` evenly spaced
frames, at least 100 or all of a shorter episode), reduced per channel over the sampled frames
and pixels, scaled to [0, 1] and shaped (3, 1, 1); their ``count`` is the number of sampled
frames. Vector features are reduced over the frames; scalar columns keep shape (1,).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def estimate_num_samples(
    n: int, min_samples: int = 100, max_samples: int = 10_000, power: float = 0.75
) -> int:
    """How many frames of an `n`-frame episode the image statistics sample (LeRobot's rule)."""
    if n < min_samples:
        min_samples = n
    return max(min_samples, min(int(n**power), max_samples))


def sample_indices(n: int) -> np.ndarray:
    """The evenly spaced frame numbers the image statistics sample."""
    k = estimate_num_samples(n)
    return np.round(np.linspace(0, n - 1, k)).astype(int)


def image_stats(frames: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of uint8 [T, H, W, 3] frames: per channel, (3, 1, 1), in [0, 1].

    The same numbers as LeRobot's reduction over (frames, height, width) of the sampled
    frames, computed exactly from each channel's 256-bin histogram (a two-pass mean and
    variance in float64), which is many times faster than reducing the pixels directly.
    """
    sampled = frames[sample_indices(frames.shape[0])]
    hist = np.stack([np.bincount(sampled[..., c].ravel(), minlength=256) for c in range(3)]).astype(
        np.float64
    )
    values = np.arange(256, dtype=np.float64)
    n = hist.sum(axis=1)
    mean = hist @ values / n
    var = (hist * (values[None, :] - mean[:, None]) ** 2).sum(axis=1) / n
    seen = hist > 0
    lo = np.array([values[s].min() for s in seen])
    hi = np.array([values[s].max() for s in seen])

    def shaped(v: np.ndarray) -> np.ndarray:
        return (v / 255.0).reshape(3, 1, 1)

    return {
        "min": shaped(lo),
        "max": shaped(hi),
        "mean": shaped(mean),
        "std": shaped(np.sqrt(var)),
        "count": np.array([len(sampled)]),
    }


def array_stats(data: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics over the first axis; a 1-D column keeps shape (1,)."""
    keep = data.ndim == 1
    return {
        "min": np.min(data, axis=0, keepdims=keep),
        "max": np.max(data, axis=0, keepdims=keep),
        "mean": np.mean(data, axis=0, keepdims=keep),
        "std": np.std(data, axis=0, keepdims=keep),
        "count": np.array([len(data)]),
    }


def episode_stats(
    columns: Mapping[str, np.ndarray], images: Mapping[str, np.ndarray]
) -> dict[str, dict[str, np.ndarray]]:
    """The statistics of every column and every image feature of one episode."""
    out = {key: array_stats(v) for key, v in columns.items()}
    for key, frames in images.items():
        out[key] = image_stats(frames)
    return out


def serialize(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    """The statistics as JSON-compatible nested lists."""
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}


def aggregate(stats: list[Mapping[str, Mapping[str, Any]]]) -> dict[str, dict[str, np.ndarray]]:
    """Statistics of several episodes together: LeRobot's ``aggregate_stats``.

    Weighted means, pooled variances, the extremes of the extremes, summed counts.
    """
    keys = sorted({k for s in stats for k in s})
    out: dict[str, dict[str, np.ndarray]] = {}
    for key in keys:
        parts = [{s: np.asarray(v) for s, v in d[key].items()} for d in stats if key in d]
        means = np.stack([p["mean"] for p in parts]).astype(np.float64)
        variances = np.stack([p["std"] for p in parts]).astype(np.float64) ** 2
        counts = np.stack([p["count"] for p in parts]).astype(np.float64)
        total = counts.sum(axis=0)
        while counts.ndim < means.ndim:
            counts = np.expand_dims(counts, -1)
        mean = (means * counts).sum(axis=0) / total
        var = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
        out[key] = {
            "min": np.min(np.stack([p["min"] for p in parts]), axis=0),
            "max": np.max(np.stack([p["max"] for p in parts]), axis=0),
            "mean": mean,
            "std": np.sqrt(var),
            "count": total.astype(np.int64),
        }
    return out
