"""The servo baselines: the pursuit controller on the true, a noisy or a learned pose."""

from re import escape as re_escape

import numpy as np
import pytest

import uavtrack
from uavtrack import PolicyInputs, _core, testing
from uavtrack.benchmark.servo import ServoPolicy, instruction_cell, parse_servo_name
from uavtrack.cli import main
from uavtrack.errors import InvalidParameterError, PolicyRuntimeError

CELLS = {"targets": ["vehicle", "pedestrian"], "distances": ["close", "far"]}
SMALL = {**CELLS, "episodes_per_cell": 2, "progress": False}


def _scores(res):
    drop = {"wall_s", "target_pose_mae", "target_pose_invalid"}
    return [{k: v for k, v in e.items() if k not in drop} for e in res.episodes]


class TruePose:
    """A Python policy that 'perceives' perfectly: it returns the privileged true pose."""

    name = "true-pose"
    inputs = PolicyInputs(images=False, privileged=True)

    def run(self, batch):
        return np.zeros((len(batch), 25, 4), np.float32), batch.target_pose


def test_the_servo_on_the_true_pose_tracks_and_hover_does_not(tmp_path):
    servo = uavtrack.evaluate("servo", out=tmp_path, batch=4, **SMALL)
    hover = uavtrack.evaluate("hover", out=tmp_path, batch=4, **SMALL)
    assert servo.summary["policy"]["source"] == "builtin:servo"
    assert servo.sr > hover.sr and servo.atf > 3 * hover.atf, (servo.sr, servo.atf, hover.atf)
    # It flies on the truth: the pose it reports is the true one.
    assert all(e["target_pose_mae"] == 0.0 for e in servo.episodes)


def test_a_modular_servo_on_a_perfect_model_is_the_servo_on_the_truth(tmp_path):
    truth = uavtrack.evaluate("servo", out=tmp_path, **SMALL)
    modular = uavtrack.evaluate(ServoPolicy(pose=TruePose()), out=tmp_path, batch=3, **SMALL)
    assert modular.summary["policy"]["name"] == "servo-true-pose"
    assert _scores(modular) == _scores(truth)


def test_pose_noise_is_seeded_per_episode_and_costs_tracking(tmp_path):
    one = uavtrack.evaluate("servo:noise=3", out=tmp_path, run="b1", **SMALL)
    four = uavtrack.evaluate("servo:noise=3", out=tmp_path, run="b4", batch=4, **SMALL)
    assert _scores(one) == _scores(four)
    assert one.summary["policy"]["name"] == "servo-noise3"
    assert one.summary["policy"]["source"] == "builtin:servo:noise=3"
    mae = [e["target_pose_mae"] for e in one.episodes]
    # Mean absolute error over the four axes of N(0, 3 * [1, 1, 0.3, 0.1]): about 1.45 m.
    assert 1.0 < float(np.mean(mae)) < 1.9, mae
    clean = uavtrack.evaluate("servo", out=tmp_path, **SMALL)
    assert _scores(clean) != _scores(one)


def test_the_modular_servo_flies_on_the_models_pose(tmp_path):
    model = testing.constant_policy(tmp_path / "c.onnx", target_pose=True)
    res = uavtrack.evaluate(f"servo:pose={model}", out=tmp_path, **SMALL)
    assert res.summary["policy"]["name"] == "servo-constant"
    assert res.summary["policy"]["source"].startswith("builtin:servo:pose=")
    # The model says the target is where the UAV is (zeros): the error is the true pose's size.
    assert all(e["target_pose_mae"] > 0.5 for e in res.episodes)
    no_pose = testing.constant_policy(tmp_path / "n.onnx", name="no-pose")
    with pytest.raises(PolicyRuntimeError, match="returned no target_pose"):
        uavtrack.evaluate(f"servo:pose={no_pose}", out=tmp_path, **SMALL)


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("servo:speed=2", "invalid servo option 'speed=2'"),
        ("servo:noise", "invalid servo option 'noise'"),
        ("servo:noise=1,noise=2", "invalid servo option 'noise=2'"),
        ("servo:noise=nan", "invalid servo noise 'nan'"),
        ("servo:noise=-1", "invalid servo noise -1.0"),
        ("servo:noise=1e9", "invalid servo noise"),
        ("servo:pose=servo", "needs a learned model"),
        ("servo:pose=vla,noise=1", "noise= or pose=, not both"),
    ],
)
def test_bad_servo_names_are_named(tmp_path, name, message):
    with pytest.raises(InvalidParameterError, match=message):
        uavtrack.evaluate(name, out=tmp_path, **SMALL)
    assert not any(tmp_path.iterdir())


def test_the_cli_refuses_a_bad_servo_option_with_exit_code_2(tmp_path, capsys):
    code = main(["evaluate", "servo:gain=2", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert code == 2
    assert "invalid servo option 'gain=2'" in capsys.readouterr().err


def test_the_servo_reads_its_cell_from_the_instruction():
    assert instruction_cell("Track the red bicycle at a long distance.") == ("vehicle", "far")
    assert instruction_cell("Pursue the orange motorcycle at a suitable distance.") == (
        "vehicle",
        "suitable",
    )
    with pytest.raises(InvalidParameterError, match="176 prompts"):
        instruction_cell("Find the red bicycle.")
    assert parse_servo_name("servo") == {}


def test_the_controller_binding_checks_its_arrays():
    nan = np.full((2, 4), np.nan, np.float32)
    with pytest.raises(InvalidParameterError, match=r"estimates.*float32 \[1, 4\]"):
        _core.servo_chunks(nan, nan[:1], ["vehicle"], ["close"])
    with pytest.raises(InvalidParameterError, match="distances"):
        _core.servo_chunks(nan, nan, ["vehicle", "vehicle"], ["close"])
    with pytest.raises(InvalidParameterError, match="target"):
        _core.servo_chunks(nan[:1], nan[:1], ["bus"], ["close"])
    hover = _core.servo_chunks(nan[:1], nan[:1], ["vehicle"], ["close"])
    assert hover.shape == (1, 25, 4) and not hover.any()


class Blind:
    """A model that sees the target at step 0 only, then says "not in view" (NaN)."""

    name = "blind"
    inputs = PolicyInputs(images=False)

    def run(self, batch):
        pose = np.full((len(batch), 4), np.nan, np.float32)
        pose[batch.steps == 0] = (12.0, 1.0, -2.0, 0.0)
        return np.zeros((len(batch), 25, 4), np.float32), pose


def _batch(step, state=(5.0, 0.0, 0.0, 0.0)):
    return uavtrack.PolicyBatch(
        state=np.array([state], np.float32),
        instructions=("Track the red bicycle at a long distance.",),
        keys=("k",),
        steps=np.array([step]),
    )


def test_coasting_carries_the_last_estimate_by_the_uavs_motion_then_hovers():
    servo = ServoPolicy(pose=Blind(), coast=2)
    assert servo.name == "servo-blind-coast2"
    assert servo.source == "builtin:servo:pose=python:test_servo.Blind,coast=2"
    _, seen = servo.run(_batch(0))
    chunks, carried = [], []
    for step in (1, 2, 3):
        c, p = servo.run(_batch(step))
        chunks.append(c)
        carried.append(p)
    # 5 m/s forward for 0.2 s: the target 1 m nearer each step, twice; then no estimate.
    np.testing.assert_allclose(carried[0][0], seen[0] - (1.0, 0, 0, 0), atol=1e-5)
    np.testing.assert_allclose(carried[1][0], seen[0] - (2.0, 0, 0, 0), atol=1e-5)
    assert np.isnan(carried[2]).all() and not chunks[2].any() and chunks[1].any()
    # Without coasting, the first step without an estimate hovers.
    plain = ServoPolicy(pose=Blind())
    plain.run(_batch(0))
    assert not plain.run(_batch(1))[0].any()
    # A new episode starts afresh.
    assert np.isfinite(servo.run(_batch(0))[1]).all()


@pytest.mark.parametrize("coast", ["-1", "x", "1001", "2.5"])
def test_bad_coast_values_are_named(coast):
    with pytest.raises(InvalidParameterError, match=f"invalid servo coast '{re_escape(coast)}'"):
        uavtrack.load_policy(f"servo:coast={coast}")
