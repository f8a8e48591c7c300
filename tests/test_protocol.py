import json

import numpy as np
import pytest

import uavtrack
from uavtrack import _core
from uavtrack.benchmark.protocol import (
    CONSTANTS,
    HORIZON_STEPS,
    PAPER_LATENCY_S,
    TICKS_PER_STEP,
    describe,
    preset,
    protocol_label,
    resolve_protocol,
)
from uavtrack.benchmark.suites import build_suite
from uavtrack.cli import main
from uavtrack.errors import InvalidParameterError, ProtocolMismatchError


def _keyed(episodes):
    return {e.key: e.spec for e in episodes}


@pytest.mark.parametrize(
    ("suite", "filters"),
    [
        ("seen", {"towns": ["Town05"]}),
        ("seen", {"targets": ["pedestrian"], "distances": ["far"]}),
        ("seen", {"towns": ["Town07", "Town10HD"], "targets": ["vehicle"]}),
        ("unseen", {"towns": ["Town03"], "distances": ["close", "far"]}),
        ("zero-shot", {"towns": ["Town06"], "targets": ["pedestrian"]}),
    ],
)
def test_every_filtered_suite_is_a_subset_of_the_full_suite(suite, filters):
    per_cell = 5
    full = _keyed(build_suite(suite, episodes_per_cell=per_cell))
    part = build_suite(suite, episodes_per_cell=per_cell, **filters)
    assert part, filters
    for ep in part:
        assert full[ep.key] == ep.spec, ep.key
        assert ep.spec["town"] in filters.get("towns", [ep.spec["town"]])
    wanted = [
        k
        for k, s in full.items()
        if s["town"] in filters.get("towns", [s["town"]])
        and s["target_type"] in filters.get("targets", [s["target_type"]])
        and s["distance"] in filters.get("distances", [s["distance"]])
    ]
    assert [e.key for e in part] == wanted


def test_more_episodes_per_cell_keep_the_first_ones():
    small = _keyed(build_suite("seen", episodes_per_cell=5))
    large = _keyed(build_suite("seen", episodes_per_cell=10))
    assert all(large[k] == v for k, v in small.items())


def test_a_town_outside_the_suite_is_refused():
    with pytest.raises(InvalidParameterError, match="Town01 is not a town of the seen suite"):
        build_suite("seen", towns=["Town01"])


def test_presets_and_readings():
    default, strict = preset("default"), preset("strict")
    assert protocol_label(default) == "default" and protocol_label(strict) == "strict"
    assert default["fov"] == "centre" and strict["fov"] == "box"
    assert strict["d_min"] == {"vehicle": [0.0, 25.0, 35.0], "pedestrian": [0.0, 10.0, 15.0]}
    assert default["horizon"] == HORIZON_STEPS == 500
    custom = resolve_protocol("default", fov="box", horizon=200)
    assert protocol_label(custom) == "custom" and custom["horizon"] == 200
    legacy = resolve_protocol("default", start="legacy")["start"]
    assert legacy == {"scale": 3.9, "origin": "centre"}
    assert resolve_protocol(None, d_min="banded")["d_min"] == strict["d_min"]
    assert "Protocol custom: FOV box" in describe(custom)


def test_the_roads_source_is_a_reading_with_the_old_towns_for_old_specs():
    assert preset("default")["roads"] == preset("strict")["roads"] == "carla"
    carla = resolve_protocol("default")
    # Not one of the paper's readings: the preset's name stays, the description says it.
    assert protocol_label(carla) == "default"
    assert describe(carla).endswith("carla roads (docs/PROTOCOL.md).")
    # A protocol recorded before the field existed was drawn on the procedural towns.
    recorded = {k: v for k, v in carla.items() if k != "roads"}
    assert resolve_protocol(recorded)["roads"] == "procedural"
    specs = [
        uavtrack.sample_spec("Town05", 3, "vehicle", "far", protocol=p)
        for p in ("default", resolve_protocol("default", roads="procedural"))
    ]
    assert [s["protocol"]["roads"] for s in specs] == ["carla", "procedural"]
    poses = [_core.World(json.dumps(s)).actor_state()["poses"] for s in specs]
    assert not np.allclose(*poses), "other roads, other actors"
    with pytest.raises(InvalidParameterError, match="expected one of carla, procedural"):
        resolve_protocol("default", roads="osm")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"fov": "corner"}, "invalid fov 'corner'; expected one of centre, box"),
        ({"colour": 1}, "unknown protocol field 'colour'"),
        ({"d_min": 30.0}, "d_min.vehicle.close"),
        ({"tolerance": 0}, "tolerance"),
        ({"start": "feet"}, "invalid start 'feet'"),
    ],
)
def test_bad_readings_name_what_is_wrong(kwargs, message):
    with pytest.raises(InvalidParameterError, match=message):
        resolve_protocol("default", **kwargs)


def test_paper_constants_come_from_the_core():
    assert CONSTANTS["VEHICLE_MAX_DISTANCE_M"] == [25.0, 35.0, 40.0]
    assert CONSTANTS["PEDESTRIAN_MAX_DISTANCE_M"] == [10.0, 15.0, 20.0]
    assert (TICKS_PER_STEP, CONSTANTS["CHUNK_LEN"], CONSTANTS["POLICY_FRAME"]) == (5, 25, 224)
    assert PAPER_LATENCY_S == pytest.approx(0.0571)
    assert CONSTANTS["START_TABLE"]["vehicle"]["close"]["x"] == (-2.5, -1.75)


def _expert_states(state_rule: str) -> tuple[np.ndarray, np.ndarray]:
    spec = uavtrack.sample_spec("Town05", 11, "vehicle", "suitable", state=state_rule)
    world = _core.World(json.dumps(spec))
    poses, states = [world.observation()["uav_pose"]], []
    for _ in range(40):
        out = world.step(world.expert_action())
        poses.append(out["uav_pose"])
        states.append(out["state"])
    return np.asarray(poses), np.asarray(states)


def test_state_is_the_mean_velocity_over_the_control_step():
    poses, states = _expert_states("control-step")
    dt = TICKS_PER_STEP / CONSTANTS["CONTROL_HZ"]
    step = poses[1:] - poses[:-1]
    yaw = poses[1:, 3]
    forward = np.cos(yaw) * step[:, 0] + np.sin(yaw) * step[:, 1]
    np.testing.assert_allclose(states[:, 0], forward / dt, atol=1e-3)
    np.testing.assert_allclose(states[:, 2], step[:, 2] / dt, atol=1e-3)
    # The quantised expert moves in whole steps at some ticks; over a control step it is smooth.
    _, per_tick = _expert_states("tick")
    assert np.abs(np.diff(states[:, 0])).mean() < np.abs(np.diff(per_tick[:, 0])).mean()


def test_summary_records_the_protocol_and_resume_refuses_another(tmp_path, capsys):
    small = ["--targets", "vehicle", "--distances", "close", "--episodes-per-cell", "1"]
    base = ["evaluate", "hover", "--out", str(tmp_path), "--no-progress", *small]
    assert main(base) == 0
    summary = json.loads((tmp_path / "hover-seen" / "summary.json").read_text())
    assert summary["protocol"] == preset("default") and summary["protocol_label"] == "default"
    assert "Protocol default: FOV centre" in capsys.readouterr().out
    assert main([*base, "--resume", "--protocol", "strict"]) == 2
    err = capsys.readouterr().err
    assert "protocol default" in err and "asks for strict" in err
    assert main([*base, "--resume", "--fov", "box"]) == 2
    assert "asks for custom" in capsys.readouterr().err
    assert main([*base, "--resume"]) == 0


def test_report_refuses_to_mix_protocols(tmp_path, capsys):
    small = {"targets": ["vehicle"], "distances": ["close"], "episodes_per_cell": 1}
    uavtrack.evaluate("hover", out=tmp_path, run="a", progress=False, **small)
    uavtrack.evaluate("hover", out=tmp_path, run="b", progress=False, protocol="strict", **small)
    assert main(["report", str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "different protocols" in err and "under default" in err and "under strict" in err
    with pytest.raises(ProtocolMismatchError):
        uavtrack.benchmark.results.summary_tables(
            [("a", {"protocol": preset("default")}), ("b", {"protocol": preset("strict")})]
        )


def test_a_run_recorded_before_the_roads_reading_resumes_and_reports_beside_a_new_one(
    tmp_path, capsys
):
    small = {"targets": ["vehicle"], "distances": ["close"], "episodes_per_cell": 1}
    # both on the procedural towns, as every run recorded before the reading
    small["protocol"] = resolve_protocol("default", roads="procedural")
    uavtrack.evaluate("hover", out=tmp_path, run="old", progress=False, **small)
    uavtrack.evaluate("expert", out=tmp_path, run="new", progress=False, **small)
    run_json = tmp_path / "old" / "run.json"
    run = json.loads(run_json.read_text())
    del run["protocol"]["roads"]  # as every run.json written before CARLA's towns
    run_json.write_text(json.dumps(run))
    assert main(["report", str(tmp_path / "old"), str(tmp_path / "new")]) == 0
    assert "tolerance 15, horizon 500, procedural roads" in capsys.readouterr().out
    assert (
        main(
            [
                "evaluate",
                "hover",
                "--out",
                str(tmp_path),
                "--run",
                "old",
                "--resume",
                "--roads",
                "procedural",
                "--targets",
                "vehicle",
                "--distances",
                "close",
                "--episodes-per-cell",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    run["protocol"]["fov"] = "everywhere"
    run_json.write_text(json.dumps(run))
    assert main(["report", str(tmp_path / "old")]) == 2
    assert "its protocol cannot be read" in capsys.readouterr().err
