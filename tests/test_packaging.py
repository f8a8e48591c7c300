"""The package's entry points: ``uavtrack --version`` and ``python -m uavtrack``."""

import subprocess
import sys

import pytest

import uavtrack
from uavtrack import _core
from uavtrack.cli import main


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith("uavtrack ")
    assert f"(core {_core.__version__})" in out
    assert uavtrack.__version__ in out


def test_python_m_uavtrack():
    run = subprocess.run(
        [sys.executable, "-m", "uavtrack", "--version"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert f"(core {_core.__version__})" in run.stdout
    # Without a subcommand it is the CLI's usage error, as for the `uavtrack` script.
    run = subprocess.run(
        [sys.executable, "-m", "uavtrack"], capture_output=True, text=True, timeout=120, check=False
    )
    assert run.returncode == 2
    assert "usage: uavtrack" in run.stderr
