"""Run folders: where a run may go, damaged and partial files, NaN results, timings, the lock."""

import json
import os
import shutil
import subprocess
import sys
import time

import pytest

import uavtrack
from uavtrack import cli, testing
from uavtrack.benchmark.results import EvaluationResults
from uavtrack.benchmark.runs import RunLock, dumps
from uavtrack.errors import DamagedRunError, DamagedRunWarning, RunFolderError, RunLockedError

SMALL = {"targets": ["vehicle", "pedestrian"], "distances": ["close"], "episodes_per_cell": 1}
CLI_SMALL = ["--targets", "vehicle,pedestrian", "--distances", "close", "--episodes-per-cell", "1"]


def _cli(capsys, *args):
    """Runs the command line; returns (exit code, stderr)."""
    code = cli.main(["evaluate", "hover", "--no-progress", *CLI_SMALL, *args])
    return code, capsys.readouterr().err


def _strict(text):
    """Parses JSON refusing NaN / Infinity, as any strict reader of the run would."""

    def refuse(c):
        raise ValueError(f"bare {c} in JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished two-episode hover run, copied by the tests that damage it."""
    out = tmp_path_factory.mktemp("runs")
    uavtrack.evaluate("hover", out=out, run="done", progress=False, warmup=0, **SMALL)
    return out / "done"


@pytest.fixture
def run(finished, tmp_path):
    dst = tmp_path / "out" / "r"
    shutil.copytree(finished, dst)
    return dst


# 1. Run folders ------------------------------------------------------------------------------


def test_run_json_records_the_cpu_and_the_numeric_libraries(finished):
    # A learned policy's episodes are bit for bit only on one CPU and one set of libraries.
    import numpy

    machine = json.loads((finished / "run.json").read_text())["machine"]
    assert machine["cpus"] == os.cpu_count()
    assert machine["versions"]["numpy"] == numpy.__version__
    assert set(machine["versions"]) == {"numpy", "onnxruntime", "uavtrack"}
    assert machine["cpu"] is None or machine["cpu"].strip() == machine["cpu"] != ""


@pytest.mark.parametrize("layout", ["out-is-file", "out-under-file", "run-is-file"])
def test_a_file_in_the_way_is_refused_before_anything_is_written(tmp_path, capsys, layout):
    blocker = tmp_path / "blocker"
    out = {"out-is-file": blocker, "out-under-file": blocker / "sub", "run-is-file": tmp_path}
    run = "blocker" if layout == "run-is-file" else "r"
    blocker.write_text("not a folder")
    code, err = _cli(capsys, "--out", str(out[layout]), "--run", run)
    assert code == 2
    assert f"{blocker} is a file, not a folder" in err and "Traceback" not in err
    assert blocker.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]


@pytest.mark.parametrize("out", ["/proc/uavtrack-test", "/proc/sys/uavtrack-test", "/sys/uavt"])
def test_a_read_only_or_virtual_file_system_is_refused(capsys, out):
    if not os.path.isdir(os.path.dirname(out)):
        pytest.skip(f"no {os.path.dirname(out)} here")
    code, err = _cli(capsys, "--out", out)
    assert code == 2
    assert "cannot write the run folder" in err and out in err and "--out" in err
    assert not os.path.exists(out)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_a_folder_without_write_permission_is_refused(tmp_path, capsys):
    locked = tmp_path / "ro"
    locked.mkdir(mode=0o555)
    code, err = _cli(capsys, "--out", str(locked))
    assert code == 2 and f"{locked} is not writable" in err


@pytest.mark.parametrize("name", ["../escape", "a/../../escape", "..", ".", "", "/abs/escape"])
def test_run_names_that_leave_out_are_refused(tmp_path, capsys, name):
    out = tmp_path / "out"
    code, err = _cli(capsys, "--out", str(out), "--run", name)
    assert code == 2 and "choose another --run name" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_link_that_leads_out_of_out_is_refused(tmp_path, capsys):
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "link").symlink_to(tmp_path / "elsewhere")
    code, err = _cli(capsys, "--out", str(tmp_path / "out"), "--run", "link/r")
    assert code == 2 and "outside --out" in err
    assert list((tmp_path / "elsewhere").iterdir()) == []


def test_bad_arguments_are_refused_before_the_folder_is_made(tmp_path):
    for bad in ({"threads": -1}, {"videos": -1}, {"run": 5}, {"out": 3.5}):
        with pytest.raises(ValueError, match="invalid"):
            uavtrack.evaluate("hover", **({"out": tmp_path / "out"} | bad), progress=False, **SMALL)
    assert not (tmp_path / "out").exists()


# 3. Non-finite numbers -----------------------------------------------------------------------


def test_a_nan_target_pose_neither_breaks_the_summary_nor_writes_bare_nan(tmp_path, capsys):
    model = testing.constant_policy(tmp_path / "m.onnx", name="nanpose", nan_pose=True)
    res = uavtrack.evaluate(model, out=tmp_path, progress=False, **SMALL)
    assert res.summary["complete"] and len(res.episodes) == 2
    for e in res.episodes:
        assert e["target_pose_mae"] is None and e["target_pose_invalid"] == e["steps"]
        assert e["invalid_controls"] == 0
    for path in res.run_dir.rglob("*.json*"):
        for line in path.read_text().splitlines() if path.suffix == ".jsonl" else []:
            _strict(line)
        if path.suffix == ".json":
            _strict(path.read_text())
    argv = ["evaluate", str(model), "--out", str(tmp_path), "--no-progress", *CLI_SMALL]
    assert cli.main([*argv, "--resume"]) == 0
    steps = sum(e["steps"] for e in res.episodes)
    assert f"warning: {steps} target_pose predictions were NaN" in capsys.readouterr().out
    assert cli.main(["report", str(res.run_dir)]) == 0


def test_a_bare_nan_written_by_an_older_version_is_read_as_null(run, capsys):
    lines = (run / "episodes.jsonl").read_text().splitlines()
    old = json.loads(lines[0]) | {"target_pose_mae": 0.123456789}
    lines[0] = json.dumps(old).replace("0.123456789", "NaN")
    (run / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    res = EvaluationResults.load(run)
    assert res.episodes[0]["target_pose_mae"] is None
    assert cli.main(["report", str(run)]) == 0
    code, _ = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume", "--warmup", "0")
    assert code == 0
    _strict((run / "summary.json").read_text())


def test_dumps_refuses_nothing_it_has_sanitised():
    assert dumps({"a": float("nan"), "b": [float("inf"), 1.0]}) == '{"a": null, "b": [null, 1.0]}'


# 4. Damaged run files ------------------------------------------------------------------------

_DAMAGE = {
    "not an object": (
        "episodes.jsonl",
        0,
        b"[1, 2]",
        "[1, 2] is a JSON list, not an episode object",
    ),
    "no key": ("episodes.jsonl", 0, None, 'an episode object without its "key"'),
    "not utf-8": ("episodes.jsonl", 0, b'{"key": "\xff\xfe"}', "not UTF-8 text"),
    "not json": ("episodes.jsonl", 0, b'{"key": "seen/Town', "not JSON"),
    "timing no key": ("latency.jsonl", 0, None, 'a timing object without its "key"'),
    "unscorable": ("episodes.jsonl", 0, "termination", "an episode line the core cannot score"),
}


@pytest.mark.parametrize("damage", sorted(_DAMAGE))
def test_a_damaged_line_is_named_with_its_file_and_line(run, capsys, damage):
    name, index, raw, problem = _DAMAGE[damage]
    path = run / name
    lines = path.read_bytes().split(b"\n")
    if raw is None or isinstance(raw, str):
        obj = json.loads(lines[index])
        if raw is None:
            del obj["key"]
        else:
            obj[raw] = "not-a-termination"
        raw = json.dumps(obj).encode()
    lines[index] = raw
    path.write_bytes(b"\n".join(lines))  # still ends in a newline: line 1 is committed
    episodes = run / "episodes.jsonl"
    episodes.write_bytes(episodes.read_bytes().split(b"\n")[0] + b"\n")  # one episode to run
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.suffix == ".jsonl"}
    for argv in (["report", str(run)], ["evaluate", "hover", "--no-progress", *CLI_SMALL]):
        extra = ["--out", str(run.parent), "--run", "r", "--resume"] if argv[0] != "report" else []
        assert cli.main(argv + extra) == 2
        err = capsys.readouterr().err
        assert f"{path}, line 1: {problem}" in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.suffix == ".jsonl"} == before
    with pytest.raises(DamagedRunError) as info:
        EvaluationResults.load(run)
    assert info.value.line == 1 and info.value.path == str(path)


@pytest.mark.parametrize("content", [b"", b'{"policy": {"name": "hover"', b"[]"])
def test_a_damaged_run_json_is_refused_with_the_way_out(run, capsys, content):
    (run / "run.json").write_bytes(content)
    code, err = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume")
    assert code == 2 and f"{run / 'run.json'}" in err
    assert "cannot be rebuilt" in err and "--overwrite" in err and "2 finished episodes" in err
    assert cli.main(["report", str(run)]) == 2
    assert len((run / "episodes.jsonl").read_text().splitlines()) == 2


def test_an_empty_summary_of_an_unfinished_run_is_rebuilt(run, capsys):
    episodes = run / "episodes.jsonl"
    episodes.write_text(episodes.read_text().splitlines()[0] + "\n")
    (run / "summary.json").write_text("")
    shutil.rmtree(run / "tables")
    with pytest.warns(DamagedRunWarning, match="summary.json is empty; rebuilt"):
        assert EvaluationResults.load(run).summary["finished"] == 1
    code, err = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume", "--warmup", "0")
    assert code == 0 and f"{run / 'summary.json'} is empty; rebuilt" in err
    summary = _strict((run / "summary.json").read_text())
    assert summary["complete"] and summary["throughput"]["episodes"] == 1
    assert (run / "tables" / "latency.md").is_file()


# 5. Timings of a resumed episode -------------------------------------------------------------


def test_an_episode_rerun_after_its_line_was_lost_counts_its_timings_once(run, finished):
    episodes = run / "episodes.jsonl"
    # A kill after the second episode's timings, before its episode line: the line is lost.
    episodes.write_text(episodes.read_text().splitlines()[0] + "\n")
    assert len((run / "latency.jsonl").read_text().splitlines()) == 2
    res = uavtrack.evaluate(
        "hover", out=run.parent, run="r", resume=True, progress=False, warmup=0, **SMALL
    )
    assert len((run / "latency.jsonl").read_text().splitlines()) == 3
    steps = sum(e["steps"] for e in res.episodes)
    assert res.summary["latency"]["steps"] == steps
    assert [t["key"] for t in res.timings] == [e["key"] for e in res.episodes]
    assert res.timings[1] == json.loads((run / "latency.jsonl").read_text().splitlines()[2])
    assert EvaluationResults.load(finished).summary["latency"]["steps"] == steps


# 6. One run per folder -----------------------------------------------------------------------


def test_a_second_evaluation_of_a_locked_folder_is_refused(run, capsys):
    before = (run / "episodes.jsonl").read_bytes()
    with RunLock(run):
        for extra in (["--resume"], ["--overwrite"]):
            code, err = _cli(capsys, "--out", str(run.parent), "--run", "r", *extra)
            assert code == 2 and "is in use: another uavtrack evaluate holds its lock" in err
        with pytest.raises(RunLockedError):
            uavtrack.evaluate("hover", out=run.parent, run="r", resume=True, progress=False)
    assert (run / "episodes.jsonl").read_bytes() == before
    code, _ = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume")
    assert code == 0


def test_the_lock_goes_with_a_killed_process(run, capsys):
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path\n"
            "from uavtrack.benchmark.runs import RunLock\n"
            "lock = RunLock(Path(sys.argv[1])).__enter__(); print('held', flush=True)\n"
            "time.sleep(60)",
            str(run),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        code, err = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume")
        assert code == 2 and "is in use" in err
    finally:
        holder.kill()  # SIGKILL: no clean-up runs in the holder
        holder.wait()
    code, err = _cli(capsys, "--out", str(run.parent), "--run", "r", "--resume")
    assert code == 0, err


def test_run_folder_errors_are_value_errors():
    assert issubclass(RunFolderError, ValueError) and issubclass(DamagedRunError, ValueError)


def test_an_evaluation_killed_with_sigkill_resumes_with_nothing_lost(tmp_path):
    cells = ["--targets", "vehicle,pedestrian", "--distances", "close,far"]
    argv = ["evaluate", "hover", "--no-progress", *cells, "--episodes-per-cell", "10"]
    argv += ["--warmup", "0", "--out", str(tmp_path)]
    killed = subprocess.Popen(
        [sys.executable, "-m", "uavtrack.cli", *argv, "--run", "killed"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    episodes = tmp_path / "killed" / "episodes.jsonl"
    try:
        while killed.poll() is None and not (episodes.exists() and episodes.stat().st_size):
            time.sleep(0.002)
    finally:
        killed.kill()
        killed.wait()
    assert cli.main([*argv, "--run", "killed", "--resume"]) == 0
    assert cli.main([*argv, "--run", "fresh"]) == 0
    resumed, fresh = (EvaluationResults.load(tmp_path / r) for r in ("killed", "fresh"))
    strip = [
        [{k: v for k, v in e.items() if k != "wall_s"} for e in r.episodes]
        for r in (resumed, fresh)
    ]
    assert len(strip[0]) == 40 and strip[0] == strip[1]
    steps = sum(e["steps"] for e in resumed.episodes)
    assert resumed.summary["latency"]["steps"] == fresh.summary["latency"]["steps"] == steps
