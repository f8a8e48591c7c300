import json

import pytest

import uavtrack
from uavtrack.benchmark.suites import build_suite
from uavtrack.cli import main


def test_expert_tracks_hover_loses():
    specs = uavtrack.episode_grid(["Town02", "Town05"], ["vehicle", "pedestrian"], ["far"], 3)
    expert = uavtrack.summarize(uavtrack.run_builtin(specs, "expert"))
    hover = uavtrack.summarize(uavtrack.run_builtin(specs, "hover"))
    assert expert["overall"]["sr"] >= 5 / 6
    assert hover["overall"]["sr"] == 0.0
    assert hover["overall"]["atf"] < expert["overall"]["atf"] / 4


def test_summary_matches_hand_computation():
    results = [
        {
            "town": "A",
            "seed": 1,
            "target_type": "vehicle",
            "distance": "close",
            "instruction": "",
            "steps": 500,
            "tracked_steps": 480,
            "success": True,
            "termination": "success",
            "collision": False,
            "invalid_controls": 0,
        },
        {
            "town": "A",
            "seed": 2,
            "target_type": "vehicle",
            "distance": "close",
            "instruction": "",
            "steps": 120,
            "tracked_steps": 100,
            "success": False,
            "termination": "lost",
            "collision": False,
            "invalid_controls": 3,
        },
        {
            "town": "B",
            "seed": 3,
            "target_type": "pedestrian",
            "distance": "far",
            "instruction": "",
            "steps": 60,
            "tracked_steps": 59,
            "success": False,
            "termination": "collision",
            "collision": True,
            "invalid_controls": 0,
        },
    ]
    s = uavtrack.summarize(results)
    assert s["overall"]["episodes"] == 3 and s["overall"]["successes"] == 1
    assert s["overall"]["sr"] == pytest.approx(1 / 3)
    assert s["overall"]["atf"] == pytest.approx((480 + 100 + 59) / 3)
    assert s["overall"]["collisions"] == 1
    assert s["by_cell"]["vehicle/close"]["atf"] == pytest.approx(290)
    assert s["by_town"]["B"]["sr"] == 0.0


def test_builtin_runs_do_not_depend_on_threads():
    specs = uavtrack.episode_grid(["Town07"], ["pedestrian"], ["close"], 4)
    one = uavtrack.run_builtin(specs, "perturbed", threads=1)
    two = uavtrack.run_builtin(specs, "perturbed", threads=2)
    assert one == two


def test_cli_run_expert(tmp_path, capsys):
    code = main(
        [
            "run-expert",
            "--towns",
            "unseen",
            "--episodes-per-cell",
            "2",
            "--distances",
            "far",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "| expert | Veh. / Ped. |" in out and "| hover |" in out and "Far SR (%)" in out
    assert "Protocol default: FOV centre" in out
    lines = (tmp_path / "expert.episodes.jsonl").read_text().splitlines()
    # The episodes are the unseen suite's: the same as uavtrack evaluate runs.
    keys = [e.spec["seed"] for e in build_suite("unseen", distances=["far"], episodes_per_cell=2)]
    assert [json.loads(line)["seed"] for line in lines] == keys
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["unseen/hover"]["summary"]["overall"]["episodes"] == 4
    assert summary["protocol"]["fov"] == "centre"


@pytest.mark.parametrize(
    "argv",
    [
        ["run-expert", "--towns", "Town42", "--no-progress"],
        ["run-expert", "--policies", "genius", "--no-progress"],
        ["run-expert", "--episodes-per-cell", "0", "--no-progress"],
    ],
)
def test_cli_bad_input_exits_2(argv, capsys):
    if "genius" in argv:
        # argparse rejects the value itself, with its own exit code 2.
        with pytest.raises(SystemExit) as exc:
            main(argv)
        code = exc.value.code
    else:
        code = main(argv)
    assert code == 2
    err = capsys.readouterr().err
    assert "error" in err


def test_cli_towns(capsys):
    assert main(["towns"]) == 0
    out = capsys.readouterr().out
    assert "Town10HD" in out and "unseen" in out


@pytest.mark.slow
@pytest.mark.parametrize("roads", ["procedural", "carla"])
def test_acceptance_expert_and_hover_bars(roads):
    """The issue's bar: expert SR >= 0.95 per cell (seen), >= 0.90 (unseen); hover <= 0.05."""
    for towns, bar in (("seen", 0.95), ("unseen", 0.90)):
        specs = uavtrack.episode_grid(
            uavtrack.resolve_towns(towns), episodes_per_cell=20, roads=roads
        )
        expert = uavtrack.summarize(uavtrack.run_builtin(specs, "expert"))
        for cell, agg in expert["by_cell"].items():
            assert agg["sr"] >= bar, (towns, cell, agg)
        hover = uavtrack.summarize(uavtrack.run_builtin(specs, "hover"))
        assert hover["overall"]["sr"] <= 0.05
