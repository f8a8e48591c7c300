"""The paper's transcribed tables against its own pooled numbers, and ``report --paper``.

The paper prints SR and ATF to two decimals and never its episode counts. A per-town cell
printed as (ATF, SR %) is possible for n episodes only if some k successes give SR = k / n and
some total of tracked frames T (0 <= T <= 500 n) gives ATF = T / n, both once rounded. A pooled
cell is the episode-weighted mean of its towns: successes and tracked frames summed over the
towns, divided by all their episodes. The tests search for per-town counts that make both
hold. Of 120 random one-digit changes to the tables, 95 made a test fail; most that did not
are ATFs of cells with SR 0 %, whose episode counts are the least constrained.
"""

import math
from collections.abc import Iterable

import pytest

import uavtrack
from uavtrack import cli
from uavtrack.benchmark.paper import paper_runs
from uavtrack.benchmark.paper_tables import (
    ABLATION,
    ABLATION_MODEL,
    SEEN_MAPS,
    TOWN_MODELS,
    TOWN_TABLES,
    UNSEEN_MAPS,
)
from uavtrack.benchmark.specs import DISTANCES, SEEN_TOWNS, TARGET_TYPES, UNSEEN_TOWNS

HORIZON = 500
HALF_LAST_DIGIT = 0.005 + 1e-9  # two printed decimals, with room for float error
# Largest per-town cell searched. 40 is the smallest cap at which every cell that pools at all
# does (seen UAV-Track VLA Veh. Suitable needs a town of more than 30 episodes); up to 60 the
# cells that do not pool stay the same.
MAX_TOWN_EPISODES = 40
SUITE_TOWNS = {"seen": SEEN_TOWNS, "unseen": UNSEEN_TOWNS}
CELLS = [f"{t}/{d}" for t in TARGET_TYPES for d in DISTANCES]
BOTH = ("atf", "sr")
# The seen cells whose pooled (ATF, SR) no per-town counts reproduce, as printed in the paper
# (see uavtrack.benchmark.paper_tables), each with the metrics that still pool when taken alone:
# WALL-OSS's pooled Ped. Suitable SR of 2.44 % over towns of 0 %, three more pooled cells of
# tab:seen_maps, and the whole seen row of the ablation model.
NOT_POOLING = {
    ("seen", "WALL-OSS", "vehicle/far"): ("sr",),
    ("seen", "WALL-OSS", "pedestrian/suitable"): ("atf",),
    ("seen", "pi0.5", "vehicle/far"): BOTH,
    ("seen", "pi0.5", "pedestrian/far"): BOTH,
    ("seen", ABLATION_MODEL, "vehicle/close"): BOTH,
    ("seen", ABLATION_MODEL, "vehicle/suitable"): ("atf",),
    ("seen", ABLATION_MODEL, "vehicle/far"): BOTH,
    ("seen", ABLATION_MODEL, "pedestrian/close"): BOTH,
    ("seen", ABLATION_MODEL, "pedestrian/suitable"): BOTH,
    ("seen", ABLATION_MODEL, "pedestrian/far"): ("atf",),
}
# The one pooled value outside its towns' range: WALL-OSS seen Ped. Suitable SR.
OUT_OF_RANGE = {("seen", "WALL-OSS", "pedestrian/suitable", "sr")}


def _paper_summaries(suite):
    return {name.removesuffix(" (paper)"): s for name, s in paper_runs({suite}) if "by_cell" in s}


def _printed(cell):
    """(ATF, SR %) of a summary cell, as the paper printed them."""
    return cell["atf"], 100 * cell["sr"]


def _episode_counts(atf, sr_percent, max_n, metrics=BOTH):
    """(n, k, lowest T, highest T) for every n <= max_n that prints as given.

    Only the metrics named are checked; k (without "sr") or T (without "atf") is then 0.
    """
    out = []
    for n in range(1, max_n + 1):
        k, low, high = 0, 0, 0
        if "sr" in metrics:
            k = round(sr_percent * n / 100)
            if abs(100 * k / n - sr_percent) > HALF_LAST_DIGIT:
                continue
        if "atf" in metrics:
            low = max(0, math.ceil(n * (atf - HALF_LAST_DIGIT)))
            high = min(HORIZON * n, math.floor(n * (atf + HALF_LAST_DIGIT)))
        if low <= high:
            out.append((n, k, low, high))
    return out


def _merge(intervals: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for low, high in sorted(intervals):
        if merged and low <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], high))
        else:
            merged.append((low, high))
    return merged


def _pools(towns, pooled, metrics=BOTH):
    """Whether per-town counts exist that print every town's values and the pooled ones.

    A dynamic programme over the towns: (episodes, successes) so far -> the possible totals of
    tracked frames, kept as merged integer intervals. Only the metrics named are checked.
    """
    states = {(0, 0): [(0, 0)]}
    for atf, sr in towns:
        grown: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for (n0, k0), frames in states.items():
            for n, k, low, high in _episode_counts(atf, sr, MAX_TOWN_EPISODES, metrics):
                grown.setdefault((n0 + n, k0 + k), []).extend(
                    (a + low, b + high) for a, b in frames
                )
        states = {key: _merge(frames) for key, frames in grown.items()}
    atf, sr = pooled
    for (n, k), frames in states.items():
        if "sr" in metrics and abs(100 * k / n - sr) > HALF_LAST_DIGIT:
            continue
        if "atf" not in metrics:
            return True
        low, high = math.ceil(n * (atf - HALF_LAST_DIGIT)), math.floor(n * (atf + HALF_LAST_DIGIT))
        if any(max(a, low) <= min(b, high) for a, b in frames):
            return True
    return False


def _pooled_cells():
    """(suite, model, cell, pooled (ATF, SR), per-town [(ATF, SR)]) for every pooled cell."""
    for suite, towns in SUITE_TOWNS.items():
        for model, s in _paper_summaries(suite).items():
            for cell in CELLS:
                per_town = [_printed(s["by_town_cell"][t][cell]) for t in towns]
                yield suite, model, cell, _printed(s["by_cell"][cell]), per_town


def test_town_tables_have_the_six_models_for_each_of_our_towns():
    assert set(TOWN_TABLES) == set(SEEN_TOWNS) | set(UNSEEN_TOWNS)
    for town, table in TOWN_TABLES.items():
        assert tuple(table) == TOWN_MODELS, town
        for model, (vehicle, pedestrian) in table.items():
            assert len(vehicle) == len(pedestrian) == 2 * len(DISTANCES), (town, model)


def test_every_town_cell_prints_as_some_count_of_episodes():
    for town, table in TOWN_TABLES.items():
        for model, row in table.items():
            for values in row:
                for atf, sr in zip(values[0::2], values[1::2], strict=True):
                    assert _episode_counts(atf, sr, MAX_TOWN_EPISODES), (town, model, atf, sr)


def test_pooled_tables_are_episode_weighted_means_of_the_town_tables():
    not_pooling = {
        (suite, model, cell)
        for suite, model, cell, pooled, towns in _pooled_cells()
        if not _pools(towns, pooled)
    }
    assert not_pooling == set(NOT_POOLING)


def test_cells_that_do_not_pool_pool_in_the_expected_metrics_alone():
    for suite, model, cell, pooled, towns in _pooled_cells():
        if (suite, model, cell) in NOT_POOLING:
            alone = tuple(m for m in BOTH if _pools(towns, pooled, (m,)))
            assert alone == NOT_POOLING[suite, model, cell], (suite, model, cell)


def test_pooled_values_lie_between_their_towns():
    outside = set()
    for suite, model, cell, pooled, towns in _pooled_cells():
        for i, metric in enumerate(("atf", "sr")):
            values = [t[i] for t in towns]
            if not min(values) - 1e-9 <= pooled[i] <= max(values) + 1e-9:
                outside.add((suite, model, cell, metric))
    assert outside == OUT_OF_RANGE


def test_the_ablation_repeats_the_main_tables_uav_track_vla_rows():
    assert ABLATION["seen"]["UAV-Track VLA"] == SEEN_MAPS["UAV-Track VLA"]
    assert ABLATION["unseen"]["UAV-Track VLA"] == UNSEEN_MAPS["UAV-Track VLA"]
    assert set(ABLATION["seen"]) == set(ABLATION["unseen"]) == {ABLATION_MODEL, "UAV-Track VLA"}


@pytest.mark.parametrize("suite", ["seen", "unseen"])
def test_paper_runs_carry_each_town_of_the_suite_laid_out_like_a_run(suite):
    summaries = _paper_summaries(suite)
    assert tuple(summaries) == TOWN_MODELS
    for model, s in summaries.items():
        assert s["suite"] == suite
        assert tuple(s["by_town_cell"]) == SUITE_TOWNS[suite], model
        for cells in s["by_town_cell"].values():
            assert set(cells) == set(s["by_cell"]) == set(CELLS)
            assert all(set(c) == {"atf", "sr", "episodes"} for c in cells.values())
    town10 = summaries["UAV-Track VLA"]["by_town_cell"].get("Town10HD", {})
    if suite == "seen":  # the paper's "Town10", first cell: ATF 82.90, SR 10 %
        assert town10["vehicle/close"] == {"atf": 82.90, "sr": 0.10, "episodes": 0}
    only = dict(paper_runs({suite}, towns={"Town05", "Town03"}))
    assert set(only["ACT (paper)"]["by_town_cell"]) == {"Town05", "Town03"} & set(
        SUITE_TOWNS[suite]
    )


def test_report_with_paper_shows_per_town_and_ablation_rows_for_the_runs_towns(tmp_path, capsys):
    # 5 per cell: one episode of the cell in each seen town (3 of them in each unseen town).
    small = {"targets": ["vehicle"], "distances": ["close"], "episodes_per_cell": 5}
    uavtrack.evaluate("hover", towns=["Town10HD"], out=tmp_path, progress=False, **small)
    uavtrack.evaluate("hover", "unseen", towns=["Town01"], out=tmp_path, progress=False, **small)
    runs = [str(tmp_path / "hover-seen"), str(tmp_path / "hover-unseen")]
    assert cli.main(["report", *runs, "--paper"]) == 0
    out = capsys.readouterr().out
    town10 = out.split("**Detailed tracking performance on Town10HD**")[1].split("**")[0]
    assert "| UAV-Track VLA (paper) | 82.90 | 10.00 | 154.71 | 35.71 |" in town10
    assert "| UAV-Track VLA w/o Aux Head (paper) | 61.85 | 7.69 |" in town10
    assert "\n| hover | " in town10  # the run beside the paper
    town01 = out.split("**Detailed tracking performance on Town01**")[1].split("**")[0]
    assert "| ACT (paper) | 22.80 | 0.00 | 28.88 |" in town01
    # the ablation model in the pooled tables, seen and unseen
    assert "| UAV-Track VLA w/o Aux Head (paper) | Veh. / Ped. | 80.45 / 125.43 |" in out
    assert "| UAV-Track VLA w/o Aux Head (paper) | Veh. / Ped. | 70.22 / 96.96 |" in out
    assert "Town02" not in out  # no per-town paper rows for towns the runs do not cover
    town_tables = out.split("**Detailed tracking")[1:]
    town_tables[-1] = town_tables[-1].split("**Inference efficiency**")[0]
    assert len(town_tables) == 2  # Town01 and Town10HD
    # a town is seen or unseen, so its rows need no suite label
    assert not any("[seen]" in t or "[unseen]" in t for t in town_tables)
