"""The reference model shipped inside the package: `uavtrack evaluate vla`."""

import json

import pytest

import uavtrack
from uavtrack import cli
from uavtrack.benchmark import policy
from uavtrack.errors import PolicyLoadError

MAX_BUNDLED_BYTES = 30 * 2**20  # the model issue's budget for the package


def test_the_bundled_reference_model_follows_the_contract_and_fits_the_budget():
    import onnx

    path = policy.bundled_policy_path("vla")
    assert path.stat().st_size <= MAX_BUNDLED_BYTES
    assert onnx.load(str(path)).ir_version <= 9  # onnxruntime 1.17, the lowest supported
    loaded = policy.load_policy("vla")
    assert isinstance(loaded, uavtrack.OnnxPolicy)
    assert loaded.name == "uavtrack-vla"
    assert loaded.inputs.images and loaded.inputs.noise and not loaded.inputs.privileged


def test_evaluate_vla_flies_the_bundled_model(tmp_path, capsys):
    args = ["evaluate", "vla", "--targets", "vehicle", "--distances", "close",
            "--episodes-per-cell", "1", "--horizon", "8", "--out", str(tmp_path),
            "--no-progress"]  # fmt: skip
    assert cli.main(args) == 0
    summary = json.loads((tmp_path / "uavtrack-vla-seen" / "summary.json").read_text())
    assert summary["overall"]["episodes"] == 1
    assert "uavtrack-vla" in capsys.readouterr().out


def test_a_bundled_policy_missing_from_the_installation_is_named(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(policy.BUNDLED_POLICIES, "gone", "gone.onnx")
    with pytest.raises(PolicyLoadError, match="'gone' is missing from this installation"):
        policy.load_policy("gone")
    assert cli.main(["evaluate", "gone", "--quick", "--out", str(tmp_path)]) == 2
    assert "reinstall uavtrack" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written
