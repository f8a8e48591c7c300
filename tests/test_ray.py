"""evaluate and collect over Ray, on a local 2-CPU cluster: same results, faults, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray")

import uavtrack  # noqa: E402
from uavtrack import cli  # noqa: E402
from uavtrack.benchmark.distributed import RayConfig, active_sessions  # noqa: E402
from uavtrack.benchmark.policy import PolicyBatch, PolicyInputs  # noqa: E402
from uavtrack.data import collect  # noqa: E402
from uavtrack.errors import (  # noqa: E402
    InvalidParameterError,
    PolicyRuntimeError,
    WorkerLostError,
)
from uavtrack.testing import broken_policy, velocity_policy  # noqa: E402

pytestmark = pytest.mark.ray

HORIZON = 60
# The quick seen suite, shortened: 12 episodes.
SUITE: dict[str, Any] = {"quick": True, "horizon": HORIZON, "progress": False}


@pytest.fixture(scope="module", autouse=True)
def cluster() -> Any:
    # One small cluster for the module; evaluate(ray=True) uses it and leaves it running.
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    # The policies defined here travel by value: the workers cannot import this test module.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


def _episodes(run_dir: Path) -> list[dict]:
    lines = [json.loads(x) for x in (run_dir / "episodes.jsonl").read_text().splitlines()]
    for d in lines:
        d.pop("wall_s")  # timings aside
    return lines


def _by_key(run_dir: Path) -> dict[str, dict]:
    lines = _episodes(run_dir)
    keys = [d["key"] for d in lines]
    assert len(keys) == len(set(keys)), "an episode was written twice"
    return {d["key"]: d for d in lines}


def _scores(res: uavtrack.EvaluationResults) -> dict:
    s = res.summary
    return {k: s[k] for k in ("overall", "by_cell", "by_town", "finished", "total")}


@pytest.fixture(scope="module")
def onnx_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # Images, noise and tokens: every input the workers have to rebuild the same way.
    return velocity_policy(tmp_path_factory.mktemp("model") / "velocity.onnx", noise=True)


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory: pytest.TempPathFactory, onnx_model: Path) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("local")
    runs = {}
    for name, policy in (("expert", "expert"), ("onnx", onnx_model)):
        uavtrack.evaluate(policy, out=out, run=name, **SUITE)
        runs[name] = out / name
    return runs


@pytest.mark.parametrize("batch", [1, 2])
@pytest.mark.parametrize("which", ["expert", "onnx"])
def test_a_ray_run_equals_a_local_run_episode_by_episode(
    tmp_path: Path, local_runs: dict[str, Path], onnx_model: Path, which: str, batch: int
) -> None:
    policy = "expert" if which == "expert" else onnx_model
    res = uavtrack.evaluate(policy, out=tmp_path, run="r", batch=batch, ray=True, **SUITE)
    local = uavtrack.EvaluationResults.load(local_runs[which])
    assert _by_key(tmp_path / "r") == _by_key(local_runs[which])
    assert _scores(res) == _scores(local)
    t = res.summary["throughput"]
    assert t["episodes"] == 12 and t["ray"]["workers"] == 2 and t["ray"]["worker_deaths"] == 0
    # One timing line per episode, as a local run writes, and the latency table from them.
    timings = (tmp_path / "r/latency.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["key"] for x in timings) == sorted(_by_key(tmp_path / "r"))
    assert res.summary["latency"]["step"]["count"] > 0


class Expert:
    """A Python policy (shipped pickled): the privileged expert, slowed a little per call."""

    name = "py-expert"
    inputs = PolicyInputs(images=False, privileged=True)

    def __init__(
        self,
        fail_key: str | None = None,
        sleep: float = 0.0,
        kill_key: str | None = None,
        hold: tuple[str, Path] | None = None,
    ) -> None:
        self.fail_key = fail_key
        self.sleep = sleep
        self.kill_key = kill_key
        self.hold = hold

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, None]:
        if self.kill_key in batch.keys:
            os.kill(os.getpid(), signal.SIGKILL)  # this worker dies on this episode, always
        if self.hold is not None:
            key, marker = self.hold
            if key in batch.keys and int(batch.steps.max()) == 10 and not marker.exists():
                # Mid-episode, once: say which process runs it, then wait to be killed.
                marker.write_text(str(os.getpid()))
                time.sleep(120)
        if self.fail_key in batch.keys and int(batch.steps.max()) >= 5:
            raise PolicyRuntimeError("policy 'py-expert' broke on purpose")
        if self.sleep:
            time.sleep(self.sleep)
        assert batch.expert is not None
        return batch.expert("expert"), None


def test_a_worker_killed_mid_run_loses_and_duplicates_no_episode(
    tmp_path: Path, local_runs: dict[str, Path]
) -> None:
    # The worker running episode 4 stops at its step 10 and names its process; the test then
    # kill -9s that process, mid-episode and mid-run, whatever the machine's load.
    keys = list(_by_key(local_runs["expert"]))
    marker = tmp_path / "holding.pid"
    policy = Expert(hold=(keys[4], marker))
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["res"] = uavtrack.evaluate(
                policy, out=tmp_path, run="r", ray=RayConfig(chunk=1), **SUITE
            )
        except BaseException as e:  # noqa: BLE001 - re-raised below
            box["error"] = e

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120
    while not (marker.exists() and marker.read_text()):
        assert time.monotonic() < deadline and thread.is_alive(), box
        time.sleep(0.01)
    os.kill(int(marker.read_text()), signal.SIGKILL)
    thread.join(180)
    assert not thread.is_alive()
    if "error" in box:
        raise box["error"]
    stats = box["res"].summary["throughput"]["ray"]
    assert stats["worker_deaths"] >= 1 and stats["retried_chunks"] >= 1
    # Every episode exactly once, and each the same as in the local run of the expert.
    assert _by_key(tmp_path / "r") == _by_key(local_runs["expert"])
    lines = (tmp_path / "r/episodes.jsonl").read_text().splitlines()
    assert len(lines) == len(keys)
    assert not active_sessions()


def test_an_episode_that_keeps_killing_its_worker_stops_the_run_after_the_bound(
    tmp_path: Path, local_runs: dict[str, Path]
) -> None:
    keys = list(_by_key(local_runs["expert"]))
    policy = Expert(kill_key=keys[3])
    config = RayConfig(chunk=1, max_retries=1)
    with pytest.raises(WorkerLostError, match=f"episode {keys[3]} lost its Ray worker 2 times"):
        uavtrack.evaluate(policy, out=tmp_path, run="r", ray=config, **SUITE)
    kept = _by_key(tmp_path / "r")
    assert keys[3] not in kept
    expected = _by_key(local_runs["expert"])
    assert kept == {k: expected[k] for k in kept}
    # The rest runs locally on resume (the policy without its kill switch).
    uavtrack.evaluate(Expert(), out=tmp_path, run="r", resume=True, **SUITE)
    assert _by_key(tmp_path / "r") == expected


def test_a_policy_that_raises_on_a_worker_stops_the_run_as_locally(
    tmp_path: Path, local_runs: dict[str, Path]
) -> None:
    keys = list(_by_key(local_runs["expert"]))
    policy = Expert(fail_key=keys[5])
    with pytest.raises(PolicyRuntimeError) as here:
        uavtrack.evaluate(policy, out=tmp_path, run="local", **SUITE)
    with pytest.raises(PolicyRuntimeError) as there:
        uavtrack.evaluate(policy, out=tmp_path, run="r", ray=RayConfig(chunk=1), **SUITE)
    assert (
        str(there.value)
        == str(here.value)
        == (f"policy 'py-expert' broke on purpose (episode {keys[5]})")
    )
    kept = _by_key(tmp_path / "r")
    assert kept and keys[5] not in kept
    expected = _by_key(local_runs["expert"])
    assert kept == {k: expected[k] for k in kept}
    # The summary of the finished episodes is written, as locally.
    summary = json.loads((tmp_path / "r/summary.json").read_text())
    assert summary["finished"] == len(kept)


def test_cli_exit_codes_on_ray(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = broken_policy(tmp_path / "raises.onnx", "raises")
    argv = ["evaluate", str(bad), "--quick", "--horizon", "20", "--no-progress"]
    assert cli.main([*argv, "--out", str(tmp_path / "a"), "--ray"]) == 1
    ray_err = capsys.readouterr().err
    assert cli.main([*argv, "--out", str(tmp_path / "b")]) == 1
    local_err = capsys.readouterr().err
    assert "raised in session.run" in ray_err
    # Ray's own processes log to the same stderr (a gcs_server line can come first while the
    # cluster shuts down); the CLI's error line must be the local run's, word for word.
    ours = [line for line in ray_err.splitlines() if line.startswith("uavtrack: ")]
    assert ours and ours[0] == local_err.splitlines()[0]
    assert "finished episodes are kept" in ray_err
    # Bad input is still exit 2, before anything runs: videos are local only.
    assert cli.main(["evaluate", "expert", "--quick", "--videos", "1", "--ray"]) == 2
    assert "videos" in capsys.readouterr().err


def test_an_unpicklable_python_policy_is_a_clear_error(tmp_path: Path) -> None:
    policy = Expert()
    policy.lock = threading.Lock()  # type: ignore[attr-defined]
    with pytest.raises(InvalidParameterError, match="cannot be pickled"):
        uavtrack.evaluate(policy, out=tmp_path, ray=True, **SUITE)
    assert not list(tmp_path.rglob("*.json*"))  # refused before anything is written


def _cut(run_dir: Path, keep: int) -> None:
    """What a kill after `keep` episodes leaves (a half-written line too)."""
    path = run_dir / "episodes.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:keep]) + lines[keep][:20])


@pytest.mark.parametrize(
    "first, then", [(True, None), (None, True)], ids=["ray-local", "local-ray"]
)
def test_resume_across_local_and_ray(
    tmp_path: Path, local_runs: dict[str, Path], first: Any, then: Any
) -> None:
    uavtrack.evaluate("expert", out=tmp_path, run="r", ray=first, **SUITE)
    _cut(tmp_path / "r", 5)
    res = uavtrack.evaluate("expert", out=tmp_path, run="r", resume=True, ray=then, **SUITE)
    assert res.summary["throughput"]["episodes"] == 7
    assert _by_key(tmp_path / "r") == _by_key(local_runs["expert"])
    assert _scores(res) == _scores(uavtrack.EvaluationResults.load(local_runs["expert"]))


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def test_a_ray_collection_is_the_local_one_bit_for_bit(tmp_path: Path) -> None:
    small = {
        "episodes": 5,
        "horizon": 30,
        "workers": 2,
        "mix": "expert=0.5,perturbed=0.5",
        "formats": "lerobot,hdf5",
    }
    collect(tmp_path / "local", **small)
    collect(tmp_path / "ray", ray=True, **small)
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")
    # Resumed over Ray after a local start: the same dataset again.
    collect(tmp_path / "mixed", **{**small, "episodes": 2})
    collect(tmp_path / "mixed", ray=True, resume=True, **small)
    assert _files(tmp_path / "mixed") == _files(tmp_path / "local")


def test_cli_collect_and_a_finished_run_on_ray(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = ["collect", "--out", str(tmp_path / "d"), "--episodes", "2", "--horizon", "20"]
    assert cli.main([*data, "--no-progress", "--ray"]) == 0
    assert "2 episodes, 40 frames" in capsys.readouterr().out
    run = ["evaluate", "expert", "--quick", "--horizon", "20", "--out", str(tmp_path / "r")]
    assert cli.main([*run, "--no-progress", "--ray"]) == 0
    assert "on Ray (this process's Ray): 2 workers of 1 CPU" in capsys.readouterr().out
    # Nothing left to run: no workers start, the summary is rebuilt as locally.
    assert cli.main([*run, "--no-progress", "--ray", "--resume"]) == 0
    assert "12/12 episodes" in capsys.readouterr().out


def test_an_address_where_no_cluster_runs_is_exit_2_at_once(tmp_path: Path) -> None:
    # In a fresh process: this one's Ray (the module's cluster) would be used whatever the address.
    argv = ["evaluate", "expert", "--quick", "--out", str(tmp_path), "--ray", "127.0.0.1:1"]
    t0 = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "uavtrack", *argv], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2, done.stderr
    assert "cannot connect to the Ray cluster at '127.0.0.1:1'" in done.stderr
    assert "ray start --head" in done.stderr
    assert time.monotonic() - t0 < 60


def test_a_ray_collection_with_native_frames_is_the_local_one(tmp_path: Path) -> None:
    small = {"episodes": 2, "horizon": 10, "workers": 2, "formats": "hdf5", "native": True}
    collect(tmp_path / "local", **small)
    collect(tmp_path / "ray", ray=True, **small)
    assert _files(tmp_path / "ray") == _files(tmp_path / "local")


def test_workers_writing_into_a_shared_out_give_the_local_dataset(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    small = {"episodes": 4, "horizon": 20, "workers": 2, "formats": "lerobot,hdf5"}
    collect(tmp_path / "local", **small)
    collect(tmp_path / "mixed", **{**small, "episodes": 1})  # resumed over Ray below
    # The driver must not encode or write a frame itself: both are broken in this process
    # (the workers are other processes and keep theirs).
    from uavtrack.data import hdf5, lerobot

    def no_frames_here(*args: object, **kwargs: object) -> None:
        raise AssertionError("the driver encoded frames")

    monkeypatch.setattr(lerobot, "encode_mp4", no_frames_here)
    monkeypatch.setattr(hdf5, "write_episode", no_frames_here)
    collect(tmp_path / "shared", ray=True, shared_out=True, **small)
    assert _files(tmp_path / "shared") == _files(tmp_path / "local")
    # A resume over Ray with shared writes continues the local start to the same bytes.
    collect(tmp_path / "mixed", ray=True, shared_out=True, resume=True, **small)
    assert _files(tmp_path / "mixed") == _files(tmp_path / "local")


def test_shared_out_needs_ray(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["collect", "--out", str(tmp_path / "d"), "--episodes", "1", "--shared-out"]
    assert cli.main(argv) == 2
    assert "--shared-out lets Ray workers write into --out; give --ray" in capsys.readouterr().err
