"""A Python object is a policy (the uavtrack.Policy protocol): evaluated without exporting."""

import numpy as np
import pytest

import uavtrack
from uavtrack import PolicyBatch, PolicyInputs, testing
from uavtrack.errors import InvalidParameterError, PolicyRuntimeError
from uavtrack.testing import TICK_S

SMALL = {"targets": ["vehicle", "pedestrian"], "distances": ["close"], "episodes_per_cell": 1}
TICKS = (np.arange(1, 26, dtype=np.float32) * np.float32(TICK_S)).reshape(1, 25, 1)


def _scores(res):
    """The episode results without the policy's name, timing and the auxiliary head."""
    drop = {"wall_s", "target_pose_mae", "target_pose_invalid"}
    return [{k: v for k, v in e.items() if k not in drop} for e in res.episodes]


class VelocityInNumpy:
    """testing.velocity_policy written in numpy: keeps flying at the velocity of S_t."""

    name = "velocity-numpy"
    inputs = PolicyInputs(images=False)

    def __init__(self):
        self.seen: list[PolicyBatch] = []

    def run(self, batch):
        self.seen.append(batch)
        return batch.state[:, None, :] * TICKS, None


class ExpertByHand:
    """A Python policy with privileged access that asks the world's expert."""

    name = "expert-by-hand"
    inputs = PolicyInputs(images=False, privileged=True)

    def run(self, batch):
        return batch.expert("expert"), np.zeros((len(batch), 4), np.float32)


@pytest.mark.parametrize("batch", [1, 2])
def test_a_numpy_policy_scores_exactly_as_its_onnx_export(tmp_path, batch):
    onnx = testing.velocity_policy(tmp_path / "velocity.onnx")
    ours = VelocityInNumpy()
    a = uavtrack.evaluate(ours, out=tmp_path, batch=batch, progress=False, **SMALL)
    b = uavtrack.evaluate(onnx, out=tmp_path, batch=batch, progress=False, **SMALL)
    assert _scores(a) == _scores(b) and len(a.episodes) == 2
    assert a.summary["policy"]["source"] == "python:test_python_policy.VelocityInNumpy"
    # Only what it asked for: no images, no noise, no expert; steps count from 0.
    first = ours.seen[0]
    assert first.images is None and first.noise is None and first.expert is None
    assert first.steps.tolist() == [0] * len(first) and first.state.dtype == np.float32
    assert ours.seen[1].steps.tolist() == [1] * len(ours.seen[1])
    assert first.keys[0] == "seen/Town02/vehicle/close/0000"
    assert first.instructions[0] == a.episodes[0]["instruction"]


def test_a_privileged_python_policy_is_the_builtin_expert(tmp_path):
    mine = uavtrack.evaluate(ExpertByHand(), out=tmp_path, batch=2, progress=False, **SMALL)
    builtin = uavtrack.evaluate("expert", out=tmp_path, progress=False, **SMALL)
    assert _scores(mine) == _scores(builtin) and mine.sr == 1.0
    # The auxiliary head's error is measured for any policy that returns target_pose.
    assert all(e["target_pose_mae"] > 0 for e in mine.episodes)


def test_images_come_when_asked(tmp_path):
    class Looks(VelocityInNumpy):
        inputs = PolicyInputs(images=True, noise=True)

    p = Looks()
    uavtrack.evaluate(
        p,
        out=tmp_path,
        progress=False,
        episodes_per_cell=1,
        quick=False,
        targets=["vehicle"],
        distances=["close"],
        horizon=3,
    )
    b = p.seen[0]
    assert b.images.shape == (1, 4, 224, 224, 3) and b.images.dtype == np.uint8
    assert b.noise.shape == (1, 25, 4) and b.noise.dtype == np.float32


def test_objects_that_are_not_policies_are_named(tmp_path):
    class NoRun:
        name = "x"
        inputs = PolicyInputs()

    class BadInputs(VelocityInNumpy):
        inputs = {"images": True}

    with pytest.raises(InvalidParameterError, match="lacks run"):
        uavtrack.evaluate(NoRun(), out=tmp_path, progress=False, **SMALL)
    with pytest.raises(InvalidParameterError, match="inputs is not a PolicyInputs"):
        uavtrack.evaluate(BadInputs(), out=tmp_path, progress=False, **SMALL)
    with pytest.raises(InvalidParameterError, match="uavtrack.Policy protocol"):
        uavtrack.evaluate(42, out=tmp_path, progress=False, **SMALL)
    assert not any(tmp_path.iterdir())  # refused before a run folder was made


@pytest.mark.parametrize(
    ("output", "message"),
    [
        (np.zeros((25, 4), np.float32), "expected a tuple"),
        (
            (np.zeros((1, 24, 4)), None),
            r"actions float64 \[1, 24, 4\]; expected float32 \[1, 25, 4\]",
        ),
        (
            (np.zeros((1, 25, 4)), np.zeros(4)),
            r"target_pose float64 \[4\]; expected float32 \[1, 4\]",
        ),
        ((np.array([["a"] * 4] * 25)[None], None), "actions <U1"),
    ],
)
def test_bad_outputs_are_named_with_the_shape_expected(tmp_path, output, message):
    class Bad(VelocityInNumpy):
        def run(self, batch):
            return output

    with pytest.raises(PolicyRuntimeError, match=message) as err:
        uavtrack.evaluate(Bad(), out=tmp_path, progress=False, **SMALL)
    assert "velocity-numpy" in str(err.value) and "seen/Town02/vehicle/close/0000" in str(err.value)
