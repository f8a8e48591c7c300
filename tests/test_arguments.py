"""Bad arguments at the Python boundary: a uavtrack error naming the range, never a bare
OverflowError, a string split into characters or a silently accepted wrong type."""

import os
import subprocess
import sys

import pytest

import uavtrack
from uavtrack.benchmark.suites import build_suite
from uavtrack.cli import main
from uavtrack.errors import InvalidParameterError, UnknownTownError

SMALL = {"targets": ["vehicle"], "distances": ["close"], "episodes_per_cell": 1}


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: uavtrack.sample_spec("Town05", -1, "vehicle", "close"), r"seed -1.*\[0, "),
        (lambda: uavtrack.sample_spec("Town05", 2**64, "vehicle", "close"), r"seed .*\[0, "),
        (lambda: uavtrack.sample_spec("Town05", 1.5, "vehicle", "close"), "seed 1.5"),
        (lambda: uavtrack.sample_spec("Town05", 3, "vehicle", "close", horizon=-1), "horizon"),
        (lambda: uavtrack.episode_grid(["Town02"], seed=-5), r"seed -5"),
        (lambda: uavtrack.run_builtin([], "expert", threads=-1), r"threads -1.*\[0, 256\]"),
        (lambda: uavtrack.VecEnv([], threads=2), "non-empty list of specs"),
        (lambda: uavtrack.TrackingEnv(ticks_per_step=-1), r"ticks_per_step -1.*\[1, 25\]"),
        (lambda: uavtrack.TrackingEnv(images="yes"), "images 'yes'; expected True or False"),
    ],
)
def test_out_of_range_and_mistyped_numbers_are_named(call, message):
    with pytest.raises(InvalidParameterError, match=message):
        call()


def test_vec_env_bounds_threads_and_indices():
    spec = uavtrack.sample_spec("Town02", 1, "vehicle", "close")
    with pytest.raises(InvalidParameterError, match=r"threads 10000.*\[0, 256\]"):
        uavtrack.VecEnv([spec], threads=10_000)
    vec = uavtrack.VecEnv([spec])
    with pytest.raises(InvalidParameterError, match=r"index -1.*\[0, 0\]"):
        vec.reset_at(-1, spec)


def test_a_plain_string_is_one_name_not_its_characters():
    one = build_suite(
        "seen", towns="Town05", targets="vehicle", distances="far", episodes_per_cell=5
    )
    assert {e.spec["town"] for e in one} == {"Town05"}
    assert {(e.spec["target_type"], e.spec["distance"]) for e in one} == {("vehicle", "far")}
    env = uavtrack.TrackingEnv(towns="Town07", target_types="pedestrian", images=False)
    assert env.towns == ["Town07"] and env.target_types == ["pedestrian"]


def test_empty_and_unknown_names_are_refused_at_construction():
    with pytest.raises(InvalidParameterError, match="non-empty list"):
        build_suite("seen", targets=[])
    with pytest.raises(InvalidParameterError, match="invalid towns 'Nowhere'"):
        uavtrack.TrackingEnv(towns=["Nowhere"])
    with pytest.raises(UnknownTownError, match="no towns given"):
        uavtrack.episode_grid([])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"batch": True}, "batch True"),
        ({"seed": 1.5}, "seed 1.5"),
        ({"seed": -1}, "seed -1"),
        ({"threads": -1}, "threads -1"),
        ({"device": 123}, "invalid device 123"),
        ({"resume": "no"}, "resume 'no'"),
    ],
)
def test_evaluate_checks_its_arguments_before_writing(tmp_path, kwargs, message):
    with pytest.raises(InvalidParameterError, match=message):
        uavtrack.evaluate("hover", out=tmp_path, progress=False, **SMALL, **kwargs)
    assert not any(tmp_path.iterdir()), "nothing may be written for bad arguments"


def test_cli_out_of_range_seed_exits_2(tmp_path, capsys):
    code = main(["evaluate", "hover", "--seed", "-3", "--out", str(tmp_path), "--no-progress"])
    assert code == 2
    assert "invalid seed -3" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_bug_keeps_its_traceback_and_exit_1(monkeypatch):
    # A plain ValueError from inside uavtrack is a bug, not bad input: it is not turned into
    # "uavtrack: error: ..." with exit 2.
    import uavtrack.cli as cli

    def broken(args):
        raise ValueError("an internal bug")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: _with_func(parser, "towns", broken))
    with pytest.raises(ValueError, match="an internal bug"):
        cli.main(["towns"])


def _with_func(parser, command, func):
    for action in parser._subparsers._group_actions:
        action.choices[command].set_defaults(func=func)
    return parser


def test_a_reader_that_closed_the_pipe_gets_no_traceback():
    # `uavtrack towns | head -1`: the reader is gone before the CLI writes.
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "uavtrack.cli", "towns"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            timeout=120,
            check=False,
        )
    finally:
        os.close(write_end)
    err = proc.stderr.decode()
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert proc.returncode == 128 + 13
