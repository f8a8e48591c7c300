"""95% intervals of SR and ATF: in the summary, the tables (Markdown, CSV, LaTeX) and the plot."""

import csv
import io
import json
import math

import numpy as np
import pytest
from PIL import Image

import uavtrack
from uavtrack import cli
from uavtrack.benchmark.paper import paper_runs
from uavtrack.benchmark.plots import cell_chart
from uavtrack.benchmark.results import EvaluationResults
from uavtrack.benchmark.tables import overall_table, town_table, zero_shot_group_table
from uavtrack.errors import InvalidParameterError, SpecError

Z = 1.959964


def wilson(successes, n):
    """The Wilson score interval, written out independently of the core."""
    p = successes / n
    denom = 1 + Z**2 / n
    centre = (p + Z**2 / (2 * n)) / denom
    half = Z / denom * math.sqrt(p * (1 - p) / n + Z**2 / (4 * n**2))
    return [max(0.0, centre - half), min(1.0, centre + half)]


def episode(town, target, distance, tracked, success, seed=0):
    return {
        "town": town,
        "seed": seed,
        "target_type": target,
        "distance": distance,
        "instruction": "",
        "steps": 500 if success else tracked + 15,
        "tracked_steps": tracked,
        "success": success,
        "termination": "success" if success else "lost",
        "collision": False,
        "invalid_controls": 0,
    }


@pytest.fixture
def results():
    """Seven vehicle/close episodes (3 successes) in two towns, one pedestrian/far in a third."""
    tracked = [500, 500, 500, 40, 12, 230, 75]
    eps = [
        episode("A" if i < 4 else "B", "vehicle", "close", t, t == 500, seed=i)
        for i, t in enumerate(tracked)
    ]
    return eps + [episode("C", "pedestrian", "far", 59, False, seed=9)]


def test_summary_has_wilson_sr_and_bootstrap_atf_intervals(results):
    s = uavtrack.summarize(results)
    cell = s["by_cell"]["vehicle/close"]
    assert cell["sr_ci"] == pytest.approx(wilson(3, 7), abs=1e-9)
    assert s["overall"]["sr_ci"] == pytest.approx(wilson(3, 8), abs=1e-9)
    lo, hi = cell["atf_ci"]
    assert 12 <= lo < cell["atf"] < hi <= 500
    # Deterministic, and independent of the order of the episodes.
    assert uavtrack.summarize(results) == s
    assert uavtrack.summarize(results[::-1])["by_cell"] == s["by_cell"]
    # A group of one episode: Wilson of 0/1 and a zero-width ATF interval, never NaN.
    one = s["by_town"]["C"]
    assert one["sr_ci"] == pytest.approx([0.0, wilson(0, 1)[1]], abs=1e-9)
    assert one["atf_ci"] == [59.0, 59.0]
    assert s["intervals"]["confidence"] == 0.95 and "Wilson" in s["intervals"]["sr"]
    assert s["intervals"]["atf_resamples"] == 2000


def test_atf_interval_narrows_with_more_episodes(results):
    few = uavtrack.summarize(results)["by_cell"]["vehicle/close"]
    many = uavtrack.summarize(results * 16)["by_cell"]["vehicle/close"]
    assert many["atf"] == pytest.approx(few["atf"])
    width = {k: c["atf_ci"][1] - c["atf_ci"][0] for k, c in (("few", few), ("many", many))}
    assert width["many"] < width["few"] / 3


def test_the_progress_tally_and_the_summary_are_one_aggregation(results):
    tally = uavtrack._core.Summarizer()
    for r in results:
        tally.add(r)
    overall = uavtrack.summarize(results)["overall"]
    assert len(tally) == len(results) and (tally.sr, tally.atf) == (overall["sr"], overall["atf"])
    assert tally.summary() == uavtrack.summarize(results)
    broken = [results[0], {k: v for k, v in results[1].items() if k != "tracked_steps"}]
    with pytest.raises(
        SpecError, match="invalid episode result: episode 1: missing field `tracked_steps`"
    ):
        uavtrack.summarize(broken)
    with pytest.raises(InvalidParameterError, match="a list of episode results"):
        uavtrack.summarize(results[0])


def test_build_summary_nests_town_cells_and_gives_zero_shot_groups_intervals(tmp_path):
    res = uavtrack.evaluate(
        "hover",
        "zero-shot",
        out=tmp_path,
        progress=False,
        episodes_per_cell=5,
        towns=["Town05"],
        distances=["close"],
    )
    s = res.summary
    assert set(s["by_town_cell"]) == {"Town05"}
    town_cells = s["by_town_cell"]["Town05"]
    assert town_cells == uavtrack.summarize(res.episodes)["by_cell"]
    group = s["by_group"]["distance/vehicle"]
    assert group["sr_ci"] == pytest.approx(wilson(0, group["episodes"]), abs=1e-9)
    assert "atf_ci" in group and "collisions" in group
    table = zero_shot_group_table([("hover", s)])
    rows = list(csv.DictReader(io.StringIO(table.csv())))
    assert rows[2]["group"] == "distance" and float(rows[2]["vehicle_sr_percent_lo"]) == 0.0
    assert float(rows[2]["vehicle_sr_percent_hi"]) == pytest.approx(100 * group["sr_ci"][1])


def _cell(sr, sr_ci, atf, atf_ci, episodes=20):
    return {"sr": sr, "sr_ci": sr_ci, "atf": atf, "atf_ci": atf_ci, "episodes": episodes}


@pytest.fixture
def run_summary():
    cells = {
        "vehicle/close": _cell(0.5, [0.299298, 0.700702], 250.0, [180.25, 320.5]),
        "pedestrian/close": _cell(0.0, [0.0, 0.161130], 31.5, [20.0, 44.0]),
    }
    return {"suite": "seen", "by_cell": cells, "by_town_cell": {"Town02": cells}}


def test_markdown_cells_carry_intervals_rounded_outwards(run_summary):
    table = overall_table([("model", run_summary)], "t", "T", distances=["close"])
    assert table.rows[0] == [
        "model",
        "Veh. / Ped.",
        "250.00 [180, 321] / 31.50 [20, 44]",
        "50.00 [29, 71] / 0.00 [0, 17]",
    ]
    md = table.markdown()
    assert "Wilson score for SR" in md and "bootstrap of the mean" in md
    assert "Episodes per cell: model 20." in md


def test_csv_has_numeric_lo_and_hi_columns(run_summary):
    table = overall_table([("model", run_summary)], "t", "T", distances=["close"])
    rows = list(csv.DictReader(io.StringIO(table.csv())))
    veh = rows[0]
    assert float(veh["close_atf_lo"]) == 180.25 and float(veh["close_atf_hi"]) == 320.5
    assert float(veh["close_sr_percent"]) == 50.0
    assert float(veh["close_sr_percent_lo"]) == pytest.approx(29.9298)
    assert float(veh["close_sr_percent_hi"]) == pytest.approx(70.0702)
    assert veh["close_episodes"] == "20"
    town = list(csv.DictReader(io.StringIO(town_table([("m", run_summary)], "Town02").csv())))
    assert float(town[0]["pedestrian_close_sr_percent_hi"]) == pytest.approx(16.113)


def test_latex_writes_asymmetric_plus_minus(run_summary):
    table = overall_table([("my_model", run_summary)], "t", "T", distances=["close"])
    tex = table.latex()
    row = r"my\_model & Veh. / Ped. & $250.00^{+70.5}_{-69.8}$ / $31.50^{+12.5}_{-11.5}$ & "
    row += r"$50.00^{+20.1}_{-20.1}$ / $0.00^{+16.2}_{-0.0}$ \\"
    assert row in tex
    assert r"{\footnotesize $^{+}_{-}$: 95\% interval" in tex
    town = town_table([("m", run_summary)], "Town02").latex()
    assert "$250.00^{+70.5}_{-69.8}$ & $50.00^{+20.1}_{-20.1}$" in town


def test_paper_rows_and_old_summaries_render_without_intervals(run_summary):
    old = {
        "suite": "seen",
        "by_cell": {
            k: {m: v for m, v in c.items() if not m.endswith("_ci")}
            for k, c in run_summary["by_cell"].items()
        },
    }
    paper = [(m, s) for m, s in paper_runs({"seen"}) if "by_cell" in s]
    runs = paper + [("old", old), ("new", run_summary)]
    table = overall_table(runs, "t", "T")
    md = table.markdown()
    assert "| UAV-Track VLA (paper) | Veh. / Ped. | 98.47 / 203.93 | 12.73 / 31.82 |" in md
    assert "| old | Veh. / Ped. | 250.00 / 31.50 | 50.00 / 0.00 | - / - |" in md
    assert "| new | Veh. / Ped. | 250.00 [180, 321] / 31.50 [20, 44] |" in md
    assert "Rows without intervals report no episode counts" in md
    tex = table.latex()
    assert r"UAV-Track VLA (paper) & Veh. / Ped. & 98.47 / 203.93 & 12.73 / 31.82 &" in tex
    rows = list(csv.DictReader(io.StringIO(table.csv())))
    paper = next(r for r in rows if r["model"] == "UAV-Track VLA (paper)")
    assert paper["close_atf"] == "98.47" and paper["close_atf_lo"] == ""
    only_old = overall_table([("old", old)], "t", "T")
    assert only_old.note == "" and "[" not in only_old.markdown()


def test_report_rebuilds_intervals_for_a_run_saved_without_them(tmp_path, capsys):
    uavtrack.evaluate("hover", out=tmp_path, progress=False, targets=["vehicle"], distances=["far"])
    run = tmp_path / "hover-seen"
    saved = json.loads((run / "summary.json").read_text())

    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if not k.endswith("_ci") and k != "intervals"}
        return x

    (run / "summary.json").write_text(json.dumps(strip(saved)))
    loaded = EvaluationResults.load(run)
    assert (
        loaded.summary["by_cell"]["vehicle/far"]["sr_ci"]
        == saved["by_cell"]["vehicle/far"]["sr_ci"]
    )
    assert cli.main(["report", str(run), "--paper"]) == 0
    out = capsys.readouterr().out
    n = saved["by_cell"]["vehicle/far"]["episodes"]
    hi = math.ceil(100 * wilson(0, n)[1])
    assert f"/ - | 0.00 [0, {hi}] / - |" in out


def test_cell_chart_draws_the_intervals(tmp_path, run_summary):
    bare = {
        "by_cell": {k: {"sr": c["sr"], "atf": c["atf"]} for k, c in run_summary["by_cell"].items()}
    }
    with_bars = np.asarray(Image.open(cell_chart(run_summary, tmp_path / "a.png")))
    without = np.asarray(Image.open(cell_chart(bare, tmp_path / "b.png")))
    # The SR panel spans x 70..430, y 110 (100 %) ..380 (0 %); the vehicle/close bar is 40 px wide
    # from x = 90, so its error bar runs at x = 108 from 70.07 % (y 191) to 29.93 % (y 299),
    # above the bar's top at 50 % (y 245) on white paper.
    column = slice(193, 243), 108
    assert (with_bars[column].sum(axis=-1) < 150).all()
    assert (without[column] == 255).all()
