"""The paper's reported numbers, to set beside a run (``uavtrack report --paper``).

From "UAV-Track VLA: Embodied Aerial Tracking via Vision-Language-Action Models": the tables
"Quantitative results on Seen Maps", "Zero-shot performance on Unseen Maps", "Inference
Efficiency Comparison" and "Normalized Performance Impact of Single-Variable Prompt
Substitution". They were measured in CARLA, not in this engine's city: read them as the
paper's reference points, not as scores of the same episodes.
"""

from __future__ import annotations

from typing import Any

from .specs import DISTANCES

# model -> per distance (close, suitable, far): (veh ATF, ped ATF, veh SR %, ped SR %)
_SEEN: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "ACT": ((36.00, 18.50, 0, 0), (30.17, 20.70, 0, 0), (33.24, 21.52, 0, 0)),
    "WALL-OSS": ((25.67, 44.51, 0, 0), (47.80, 55.88, 0, 2.44), (40.29, 41.62, 0, 0)),
    "pi0": ((67.14, 86.27, 1.43, 0), (94.53, 142.78, 7.35, 18.75), (89.14, 133.53, 3.39, 17.65)),
    "pi0.5": (
        (81.07, 110.44, 5.56, 7.41),
        (138.55, 191.97, 22.54, 28.57),
        (174.81, 214.28, 33.90, 44.44),
    ),
    "UAV-Track VLA": (
        (98.47, 203.93, 12.73, 31.82),
        (164.79, 263.61, 29.61, 60.20),
        (194.91, 269.65, 37.88, 61.76),
    ),
}
_UNSEEN: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "ACT": ((31.21, 18.35, 0, 0), (31.61, 18.65, 0, 0), (39.14, 19.71, 0, 0)),
    "WALL-OSS": ((29.63, 39.30, 0, 0), (46.59, 52.56, 0, 0), (34.78, 41.82, 0, 0)),
    "pi0": (
        (76.05, 84.83, 2.63, 4.35),
        (95.22, 148.20, 10.00, 20.00),
        (76.91, 146.42, 2.22, 21.05),
    ),
    "pi0.5": (
        (83.49, 130.86, 4.88, 23.81),
        (201.72, 135.38, 33.33, 23.81),
        (128.20, 139.18, 17.07, 5.88),
    ),
    "UAV-Track VLA": (
        (75.56, 148.94, 6.67, 29.41),
        (150.00, 210.24, 29.79, 36.84),
        (159.84, 226.90, 27.91, 55.00),
    ),
}
LATENCY_S: dict[str, float] = {
    "WALL-OSS": 0.4524,
    "pi0.5": 0.0857,
    "pi0": 0.0691,
    "UAV-Track VLA": 0.0571,
}
# UAV-Track VLA: group -> (veh norm. ATF, veh norm. SR, ped norm. ATF, ped norm. SR)
PROMPT_SENSITIVITY: dict[str, tuple[float, float, float, float]] = {
    "object": (1.46, 1.60, 1.04, 0.79),
    "verb": (1.30, 1.38, 2.53, 1.46),
    "distance": (1.96, 2.18, 2.39, 4.76),
}


def _summary(suite: str, rows: tuple[tuple[float, float, float, float], ...]) -> dict[str, Any]:
    cells = {}
    for d, (veh_atf, ped_atf, veh_sr, ped_sr) in zip(DISTANCES, rows, strict=True):
        cells[f"vehicle/{d}"] = {"atf": veh_atf, "sr": veh_sr / 100, "episodes": 0}
        cells[f"pedestrian/{d}"] = {"atf": ped_atf, "sr": ped_sr / 100, "episodes": 0}
    return {"suite": suite, "by_cell": cells}


def paper_runs(suites: set[str]) -> list[tuple[str, dict[str, Any]]]:
    """(name, summary) pairs of the paper's models for the suites asked for.

    The summaries carry ``by_cell`` for the seen and unseen suites, ``latency`` (mean only)
    and, for UAV-Track VLA on zero-shot, ``prompt_sensitivity``.
    """
    out: list[tuple[str, dict[str, Any]]] = []
    for suite, table in (("seen", _SEEN), ("unseen", _UNSEEN)):
        if suite in suites:
            out += [(f"{m} (paper)", _summary(suite, rows)) for m, rows in table.items()]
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
