"""--ray without Ray installed, and uavtrack's errors across processes (no Ray needed)."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from uavtrack import cli, errors
from uavtrack.errors import RayUnavailableError


@pytest.fixture
def no_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError


def test_ray_without_ray_exits_2_with_the_install_command(
    no_ray: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    assert cli.main(["evaluate", "expert", "--quick", "--out", str(out), "--ray"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'uavtrack[ray]'" in err
    assert not out.exists()  # refused before anything is written
    data = tmp_path / "data"
    assert cli.main(["collect", "--out", str(data), "--episodes", "1", "--ray", "auto"]) == 2
    assert "pip install 'uavtrack[ray]'" in capsys.readouterr().err
    assert not data.exists()


def test_python_api_without_ray(no_ray: None, tmp_path: Path) -> None:
    import uavtrack

    with pytest.raises(RayUnavailableError, match=r"pip install 'uavtrack\[ray\]'"):
        uavtrack.evaluate("expert", quick=True, out=tmp_path, ray=True)
    with pytest.raises(ValueError):  # an InvalidParameterError: exit 2 from the CLI
        uavtrack.evaluate("expert", quick=True, out=tmp_path, ray="auto")


def test_import_uavtrack_does_not_import_ray() -> None:
    code = (
        "import sys, uavtrack, uavtrack.data, uavtrack.benchmark.distributed; "
        "print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _instances() -> list[BaseException]:
    made: list[BaseException] = [
        errors.PolicyContractError("model.onnx", ["no actions output", "state is float64"]),
        errors.DamagedRunError("run/episodes.jsonl", 3, "not JSON", "remove the line"),
        errors.DamagedRunError("run/run.json", None, "empty", "rerun"),
    ]
    special = {"PolicyContractError", "DamagedRunError", "DamagedRunWarning"}
    for name in errors.__all__:
        cls = getattr(errors, name)
        if name not in special:
            made.append(cls(f"a {name}"))
    return made


@pytest.mark.parametrize("error", _instances(), ids=lambda e: type(e).__name__)
def test_every_uavtrack_error_survives_pickling(error: BaseException) -> None:
    # Ray sends a worker's exception to the driver pickled; it must come back as it was.
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error)
    assert back.__dict__ == error.__dict__
