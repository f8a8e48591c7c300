"""Paired comparisons of runs on the same episodes: the core's interval and the report's table."""

import csv
import io

import pytest

import uavtrack
from uavtrack import _core, cli
from uavtrack.benchmark.paired import paired_table
from uavtrack.errors import InvalidParameterError


def episodes(suite, tracked, successes=None, skip=()):
    """Episode lines keyed ``suite/T/vehicle/close/000k`` with the given tracked steps."""
    successes = successes or [False] * len(tracked)
    return [
        {"key": f"{suite}/T/vehicle/close/{k:04d}", "tracked_steps": t, "success": s}
        for k, (t, s) in enumerate(zip(tracked, successes, strict=True))
        if k not in skip
    ]


def test_interval_of_a_constant_difference_is_that_difference():
    base = [12, 500, 40, 230, 75, 500, 3]
    assert _core.paired_difference_interval(base, [v + 7 for v in base]) == (7.0, 7.0)
    lo, hi = _core.paired_difference_interval(base, [500, 12, 230, 40, 500, 75, 3])
    assert lo < 0.0 < hi  # the same values in another order: no difference on average


def test_interval_needs_one_value_per_episode_of_each_run():
    with pytest.raises(InvalidParameterError, match="3 and 2 values"):
        _core.paired_difference_interval([1, 2, 3], [1, 2])


def test_each_run_is_paired_with_the_first_of_its_suite_on_the_shared_episodes():
    base = [40, 10, 60, 500, 25]
    table = paired_table(
        [
            ("full", "seen", episodes("seen", base, [False, False, False, True, False])),
            # +10 on every episode but the fourth (which it loses, 500 -> 30) and without the
            # last one (not finished): paired on four episodes
            ("variant", "seen", episodes("seen", [50, 20, 70, 30, 999], skip={4})),
            ("hover", "unseen", episodes("unseen", base)),
            ("other", "unseen", episodes("unseen", base)),
        ]
    )
    assert table is not None
    rows = list(csv.DictReader(io.StringIO(table.csv())))
    assert [(r["model"], r["baseline"], r["suite"]) for r in rows] == [
        ("variant", "full", "seen"),
        ("other", "hover", "unseen"),
    ]
    variant, other = rows
    assert variant["episodes"] == "4"
    assert float(variant["atf_baseline"]) == pytest.approx((40 + 10 + 60 + 500) / 4)
    assert float(variant["atf_difference"]) == pytest.approx((10 + 10 + 10 - 470) / 4)
    assert float(variant["sr_difference_points"]) == pytest.approx(-25.0)
    assert (variant["longer"], variant["level"], variant["shorter"]) == ("3", "0", "1")
    lo, hi = float(variant["atf_difference_lo"]), float(variant["atf_difference_hi"])
    assert lo <= float(variant["atf_difference"]) <= hi
    # the same episodes flown the same way: zero difference with a zero-width interval
    assert float(other["atf_difference_lo"]) == float(other["atf_difference_hi"]) == 0.0
    assert other["level"] == "5"
    assert "| variant | full | seen | 4 | 152.50 | 42.50 | -110.0 [" in table.markdown()


def test_no_table_without_two_runs_of_a_suite():
    assert paired_table([("full", "seen", episodes("seen", [1, 2]))]) is None
    assert (
        paired_table(
            [
                ("full", "seen", episodes("seen", [1, 2])),
                ("other", "seen", episodes("zero-shot", [1, 2])),  # no key in common
            ]
        )
        is None
    )


def test_report_writes_the_paired_table_of_two_runs(tmp_path, capsys):
    for policy in ("hover", "expert"):
        uavtrack.evaluate(
            policy, out=tmp_path, progress=False, targets=["vehicle"], distances=["far"]
        )
    out = tmp_path / "report"
    runs = [str(tmp_path / "hover-seen"), str(tmp_path / "expert-seen")]
    assert cli.main(["report", *runs, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "**Paired differences on the same episodes**" in printed
    row = next(csv.DictReader(io.StringIO((out / "paired.csv").read_text())))
    assert (row["model"], row["baseline"]) == ("expert", "hover")
    # the expert tracks every far vehicle longer than hover does
    assert int(row["longer"]) == int(row["episodes"]) > 0
    assert float(row["atf_difference_lo"]) > 0.0
    assert (out / "paired.md").exists() and (out / "paired.tex").exists()


def test_runs_of_one_policy_are_told_apart_by_their_folders(tmp_path, capsys):
    small = {"targets": ["vehicle"], "distances": ["far"], "episodes_per_cell": 1}
    for run in ("before/hover-seen", "after/hover-seen", "after/hover-again"):
        folder, name = run.split("/")
        uavtrack.evaluate("hover", out=tmp_path / folder, run=name, progress=False, **small)
    loaded = [
        uavtrack.benchmark.results.EvaluationResults.load(tmp_path / r)
        for r in ("before/hover-seen", "after/hover-seen", "after/hover-again")
    ]
    assert uavtrack.benchmark.results.display_names(loaded) == [
        str(tmp_path / "before/hover-seen"),
        str(tmp_path / "after/hover-seen"),
        "hover-again",
    ]
    assert uavtrack.benchmark.results.display_names(loaded[2:]) == ["hover"]
    unseen = uavtrack.evaluate("hover", "unseen", out=tmp_path, progress=False, **small)
    assert uavtrack.benchmark.results.display_names([loaded[0], unseen]) == ["hover", "hover"]
    out = tmp_path / "report"
    runs = [str(loaded[0].run_dir), str(loaded[2].run_dir)]
    assert cli.main(["report", *runs, "--out", str(out)]) == 0
    row = next(csv.DictReader(io.StringIO((out / "paired.csv").read_text())))
    assert (row["model"], row["baseline"]) == ("hover-again", "hover-seen")
    assert int(row["level"]) == int(row["episodes"]) > 0, "the same policy on the same episodes"
