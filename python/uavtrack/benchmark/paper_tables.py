"""The paper's result tables as printed, one named table per LaTeX label.

Transcribed from the LaTeX source of "UAV-Track VLA: Embodied Aerial Tracking via
Vision-Language-Action Models"; numbers are exactly as printed (a printed ``130`` is ``130``,
SR in per cent), with no corrections. :mod:`uavtrack.benchmark.paper` turns them into run summaries.

Consistency with the pooled tables (checked in ``tests/test_paper.py``): the pooled numbers are
episode-weighted means of the per-town ones (pooled SR = all successes / all episodes, pooled
ATF = all tracked frames / all episodes), the per-town episode counts being unprinted. Per-town
counts of at most 40 episodes that reproduce every printed per-town SR and ATF and the pooled
pair exist for every cell of the unseen tables and for 26 of the 36 seen cells. They do not
exist in these seen cells, which the paper prints as they are:

* ``tab:seen_maps`` WALL-OSS Ped. Suitable: SR 2.44 % although every seen town has 0 %;
* ``tab:seen_maps`` WALL-OSS Veh. Far: no such counts give the pooled ATF 40.29, which needs a
  large share of the episodes in Town05 (45.69; the other towns are at most 35.85);
* ``tab:seen_maps`` pi0.5 Veh. Far and Ped. Far: SR and ATF each pool alone, not together;
* ``tab:ablation`` Seen, w/o Aux Head: none of its six cells pools from that model's seen
  per-town rows, and its Veh. Suitable SR 29.87 % and Ped. Far SR 39.29 % not even alone, so
  the ablation's seen row and the appendix rows look like different evaluations. Its unseen
  row pools.

Every pooled value but WALL-OSS's 2.44 % lies between its towns' lowest and highest.
"""

from __future__ import annotations

# The six models of the per-town tables, in the paper's row order; "UAV-Track VLA w/o Aux
# Head" is the ablation model of tab:ablation (printed "w/o Aux. Head" in the town tables).
TOWN_MODELS: tuple[str, ...] = (
    "ACT",
    "WALL-OSS",
    "pi0",
    "UAV-Track VLA w/o Aux Head",
    "pi0.5",
    "UAV-Track VLA",
)
ABLATION_MODEL = "UAV-Track VLA w/o Aux Head"

# Pooled tables: model -> per distance (close, suitable, far):
# (Veh. ATF, Ped. ATF, Veh. SR %, Ped. SR %), the order of the printed "Veh. / Ped." cells.
PooledRows = tuple[tuple[float, float, float, float], ...]

# tab:seen_maps: "Quantitative results on Seen Maps"
SEEN_MAPS: dict[str, PooledRows] = {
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
# tab:unseen_maps: "Zero-shot performance on Unseen Maps"
UNSEEN_MAPS: dict[str, PooledRows] = {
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
# tab:ablation: "Ablation Study: Impact of the Spatial Auxiliary Head", map type -> setting.
# Its UAV-Track VLA rows repeat those of tab:seen_maps and tab:unseen_maps.
ABLATION: dict[str, dict[str, PooledRows]] = {
    "seen": {
        ABLATION_MODEL: (
            (80.45, 125.43, 10.45, 10.00),
            (176.13, 166.67, 29.87, 23.33),
            (161.76, 183.96, 30.88, 39.29),
        ),
        "UAV-Track VLA": (
            (98.47, 203.93, 12.73, 31.82),
            (164.79, 263.61, 29.61, 60.20),
            (194.91, 269.65, 37.88, 61.76),
        ),
    },
    "unseen": {
        ABLATION_MODEL: (
            (70.22, 96.96, 3.12, 12.50),
            (174.24, 137.48, 26.83, 8.70),
            (120.98, 159.22, 16.67, 22.22),
        ),
        "UAV-Track VLA": (
            (75.56, 148.94, 6.67, 29.41),
            (150.00, 210.24, 29.79, 36.84),
            (159.84, 226.90, 27.91, 55.00),
        ),
    },
}

# Per-town tables (appendix "Detailed Per-Town Performance"): town -> model -> (Vehicle,
# Pedestrian), each the six printed values Close ATF, SR %, Suitable ATF, SR %, Far ATF, SR %.
# Every table has the six models of TOWN_MODELS.
TownRow = tuple[tuple[float, ...], tuple[float, ...]]

TOWN_TABLES: dict[str, dict[str, TownRow]] = {
    # tab:perf_town02: "Detailed Tracking Performance on Town02 (Seen Map)"
    "Town02": {
        "ACT": ((34.62, 0, 32.33, 0, 34.15, 0), (19.30, 0, 19.20, 0, 18.25, 0)),
        "WALL-OSS": ((23.33, 0, 44.59, 0, 28.54, 0), (50.14, 0, 52.86, 0, 31.60, 0)),
        "pi0": ((75.50, 10, 98.50, 11.11, 91.60, 0), (70.67, 0, 108.10, 20, 132.33, 33.33)),
        "UAV-Track VLA w/o Aux Head": (
            (106.88, 12.50, 127.20, 13.33, 123.67, 8.33),
            (127.40, 20, 130, 25, 157.14, 28.57),
        ),
        "pi0.5": (
            (80.62, 0, 178.33, 33.33, 177.30, 30),
            (101.11, 11.11, 195.83, 33.33, 193.57, 42.86),
        ),
        "UAV-Track VLA": (
            (111.25, 16.67, 125.52, 12.12, 185, 26.67),
            (182.12, 25, 200.47, 41.18, 262.20, 60),
        ),
    },
    # tab:perf_town05: "Detailed Tracking Performance on Town05 (Seen Map)"
    "Town05": {
        "ACT": ((54.31, 0, 50.31, 0, 47.38, 0), (18.29, 0, 18.29, 0, 18.71, 0)),
        "WALL-OSS": ((27, 0, 44.15, 0, 45.69, 0), (36.86, 0, 57.14, 0, 40.71, 0)),
        "pi0": ((64.56, 0, 116.50, 8.33, 95.92, 0), (92.17, 0, 167.71, 28.57, 146.80, 20)),
        "UAV-Track VLA w/o Aux Head": (
            (110.15, 7.69, 221.77, 38.46, 231.05, 75),
            (109, 0, 186.17, 0, 240, 40),
        ),
        "pi0.5": (
            (116.85, 15.38, 208.38, 46.15, 280.50, 66.67),
            (100.83, 0, 222.83, 33.33, 276.30, 60),
        ),
        "UAV-Track VLA": (
            (126.33, 16.67, 234.77, 48.57, 187.27, 36.36),
            (156, 14.29, 329.40, 80, 284, 77.78),
        ),
    },
    # tab:perf_town06: "Detailed Tracking Performance on Town06 (Seen Map)"
    "Town06": {
        "ACT": ((34.29, 0, 28.53, 0, 33, 0), (19.80, 0, 24.32, 0, 24.40, 0)),
        "WALL-OSS": ((25.14, 0, 42.26, 0, 35.85, 0), (43, 0, 62.48, 0, 43.16, 0)),
        "pi0": ((67.64, 0, 66.69, 0, 94.80, 10), (107.17, 0, 222.33, 33.33, 137, 21.43)),
        "UAV-Track VLA w/o Aux Head": (
            (65.50, 16.67, 129.50, 20, 120.30, 0),
            (180.40, 10, 187.36, 28, 168.16, 32),
        ),
        "pi0.5": ((46.45, 0, 96.29, 14.29, 90.17, 8.33), (101, 0, 189.09, 27.27, 175.76, 36.36)),
        "UAV-Track VLA": ((52, 0, 171.16, 32, 251.20, 66.67), (286.90, 60, 314.16, 76, 383.60, 80)),
    },
    # tab:perf_town07: "Detailed Tracking Performance on Town07 (Seen Map)"
    "Town07": {
        "ACT": ((36.09, 0, 32.55, 0, 34.64, 0), (18.50, 0, 20.89, 0, 18.58, 0)),
        "WALL-OSS": ((23, 0, 44.10, 0, 32.73, 0), (50.17, 0, 56.67, 0, 68.68, 0)),
        "pi0": ((71.87, 0, 119.50, 16.67, 102.50, 6.25), (83, 0, 149, 16.67, 140.80, 20)),
        "UAV-Track VLA w/o Aux Head": (
            (65.25, 0, 124.62, 15.38, 128.92, 30.77),
            (172.67, 16.67, 182.26, 26.32, 196.21, 36.84),
        ),
        "pi0.5": ((81.16, 10.53, 120.60, 6.67, 119.83, 16.67), (293, 50, 243.50, 50, 249.05, 50)),
        "UAV-Track VLA": (
            (110.55, 18.18, 131.55, 19.35, 147.67, 16.67),
            (179, 33.33, 291.84, 68.42, 278.38, 50),
        ),
    },
    # tab:perf_town10: "Detailed Tracking Performance on Town10 (Seen Map)" (our Town10HD)
    "Town10HD": {
        "ACT": ((23.57, 0, 20.29, 0, 14.50, 0), (14, 0, 19, 0, 17, 0)),
        "WALL-OSS": ((23.43, 0, 73, 0, 23, 0), (36, 0, 50.12, 0, 28, 0)),
        "pi0": ((60.06, 0, 75.60, 0, 54.91, 0), (86.20, 0, 125.50, 0, 112.43, 0)),
        "UAV-Track VLA w/o Aux Head": (
            (61.85, 7.69, 147.60, 26.67, 158.17, 41.67),
            (108.50, 0, 168.62, 25, 186.75, 37.50),
        ),
        "pi0.5": ((75, 0, 107.71, 17.65, 136.89, 22.22), (75.20, 0, 144.12, 12.50, 218.38, 50)),
        "UAV-Track VLA": (
            (82.90, 10, 154.71, 35.71, 191.46, 38.46),
            (194.40, 20, 185.73, 36.36, 165.14, 42.86),
        ),
    },
    # tab:perf_town01: "Detailed Tracking Performance on Town01 (Unseen Map)"
    "Town01": {
        "ACT": ((22.80, 0, 28.88, 0, 34.64, 0), (17.44, 0, 16.57, 0, 17.71, 0)),
        "WALL-OSS": ((27.77, 0, 48, 0, 29.45, 0), (46.62, 0, 41.33, 0, 43, 0)),
        "pi0": ((85.60, 0, 72.17, 0, 97.53, 6.67), (99.67, 0, 130.44, 11.11, 118.40, 20)),
        "UAV-Track VLA w/o Aux Head": (
            (74.25, 0, 148.07, 14.29, 132.50, 12.50),
            (92.33, 11.11, 139, 12.50, 148.20, 20),
        ),
        "pi0.5": ((81.21, 0, 244.73, 36.36, 148.75, 33.33), (134.75, 25, 83.88, 0, 113.71, 0)),
        "UAV-Track VLA": (
            (75.15, 7.69, 133.96, 22.22, 181.85, 38.46),
            (150.14, 28.57, 199.30, 30.43, 169.71, 42.86),
        ),
    },
    # tab:perf_town03: "Detailed Tracking Performance on Town03 (Unseen Map)"
    "Town03": {
        "ACT": ((38, 0, 43.83, 0, 43.25, 0), (19.50, 0, 21, 0, 22.29, 0)),
        "WALL-OSS": ((21.78, 0, 57.29, 0, 33.53, 0), (32.75, 0, 45.33, 0, 36.43, 0)),
        "pi0": ((68.67, 0, 92.57, 14.29, 60.53, 0), (85.29, 14.29, 136.67, 0, 155.67, 33.33)),
        "UAV-Track VLA w/o Aux Head": (
            (61.82, 9.09, 207.43, 50, 105.69, 7.69),
            (86.89, 11.11, 125.86, 0, 241.17, 50),
        ),
        "pi0.5": ((97.47, 6.67, 197.53, 35.29, 136.09, 18.18), (81, 0, 175, 40, 159.86, 14.29)),
        "UAV-Track VLA": (
            (72.53, 6.67, 165.33, 33.33, 151.18, 23.53),
            (150.33, 33.33, 187.67, 33.33, 295, 71.43),
        ),
    },
    # tab:perf_town04: "Detailed Tracking Performance on Town04 (Unseen Map)"
    "Town04": {
        "ACT": ((33.25, 0, 28.33, 0, 39.15, 0), (19.25, 0, 18.75, 0, 19.14, 0)),
        "WALL-OSS": ((36.92, 0, 32.58, 0, 39.93, 0), (42.14, 0, 65.29, 0, 46.33, 0)),
        "pi0": ((75.62, 6.25, 117.64, 14.29, 72.67, 0), (65.29, 0, 213, 66.67, 157.80, 0)),
        "UAV-Track VLA w/o Aux Head": (
            (74.85, 0, 166.69, 15.38, 122.08, 30.77),
            (119, 16.67, 146.12, 12.50, 96.86, 0),
        ),
        "pi0.5": (
            (68.67, 8.33, 165.18, 27.27, 109.67, 5.56),
            (158.12, 37.50, 162.12, 37.50, 150.33, 0),
        ),
        "UAV-Track VLA": (
            (78.53, 5.88, 176.82, 45.45, 149.15, 23.08),
            (147.14, 28.57, 286, 66.67, 214.17, 50),
        ),
    },
}
