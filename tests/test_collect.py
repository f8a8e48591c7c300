"""uavtrack collect: the LeRobot v2.1 layout, replay, resume and crash safety."""

from __future__ import annotations

import errno
import json
import os
import platform
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from uavtrack import cli
from uavtrack.benchmark.prompts import zero_shot_prompts
from uavtrack.benchmark.runs import RunLock
from uavtrack.benchmark.specs import SEEN_TOWNS, UNSEEN_TOWNS
from uavtrack.benchmark.suites import build_suite
from uavtrack.data import (
    COLLECT_META,
    DEFAULT_MIX,
    FORMATS,
    collect,
    episode_source,
    make_config,
    parse_mix,
    plan_episodes,
    replay,
)
from uavtrack.data import lerobot as lr
from uavtrack.data.stats import array_stats, image_stats
from uavtrack.data.video import decode_mp4, encode_mp4
from uavtrack.errors import (
    DatasetExistsError,
    DatasetMismatchError,
    DatasetWriteError,
    InvalidParameterError,
    RunFolderError,
    RunLockedError,
)

HORIZON = 30
SMALL = {"episodes": 4, "horizon": HORIZON, "workers": 2, "mix": "expert=0.5,perturbed=0.5"}


def _small(out: Path, **kw: object) -> dict:
    return collect(out, **{**SMALL, **kw})


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("collect") / "ds"
    # An 8-frame episode limit would hide the history; 30 frames show it and stay fast.
    _small(out)
    return out


def _jsonl(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def test_info_json_and_counts_match_the_files(ds: Path) -> None:
    info = json.loads((ds / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1"
    assert info["fps"] == 5 and info["chunks_size"] == 1000
    assert info["data_path"] == lr.DATA_PATH and info["video_path"] == lr.VIDEO_PATH
    fts = info["features"]
    cam = fts["observation.images.cam_high"]
    assert cam["dtype"] == "video" and cam["shape"] == [224, 224, 3]
    assert cam["names"] == ["height", "width", "channels"]
    assert cam["info"]["video.codec"] == "h264" and cam["info"]["video.pix_fmt"] == "yuv420p"
    assert fts["action"] == {"dtype": "float32", "shape": [25, 4], "names": ["tick", "axis"]}
    assert fts["action.plan"]["shape"] == [25, 4]
    for key in (
        "observation.state",
        "observation.target_pose",
        "observation.target_box",
        "observation.uav_pose",
    ):
        assert fts[key]["dtype"] == "float32" and fts[key]["shape"] == [4]
        assert len(fts[key]["names"]) == 4
    assert fts["tracked"]["dtype"] == "bool"
    for key in ("frame_index", "episode_index", "index", "task_index"):
        assert fts[key] == {"dtype": "int64", "shape": [1], "names": None}
    assert fts["timestamp"]["dtype"] == "float32"
    parquets = sorted((ds / "data").rglob("*.parquet"))
    videos = sorted((ds / "videos").rglob("*.mp4"))
    episodes = _jsonl(ds / "meta/episodes.jsonl")
    assert info["total_episodes"] == len(parquets) == len(videos) == len(episodes) == 4
    assert info["total_videos"] == 4 and info["total_chunks"] == 1
    assert info["splits"] == {"train": "0:4"}
    rows = sum(pq.read_metadata(p).num_rows for p in parquets)
    assert info["total_frames"] == rows == sum(e["length"] for e in episodes)
    assert info["total_tasks"] == len(_jsonl(ds / "meta/tasks.jsonl"))
    assert len(_jsonl(ds / "meta/episodes_stats.jsonl")) == 4
    assert not (ds / ".tmp").exists()


def test_the_video_info_is_what_lerobot_reads_from_the_file(ds: Path) -> None:
    info = json.loads((ds / "meta/info.json").read_text())["features"]
    want = info["observation.images.cam_high"]["info"]
    with av.open(str(ds / lr.video_path(0))) as f:
        s = f.streams.video[0]
        assert (s.height, s.width, s.codec.canonical_name, s.pix_fmt) == (
            want["video.height"],
            want["video.width"],
            want["video.codec"],
            want["video.pix_fmt"],
        )
        assert int(s.base_rate) == want["video.fps"] == 5
        assert not f.streams.audio


def test_parquet_columns_types_and_huggingface_metadata(ds: Path) -> None:
    f = pq.ParquetFile(ds / lr.data_path(0))
    schema = f.schema_arrow
    assert schema.names == list(lr.table_features())
    assert schema.names[-5:] == ["timestamp", "frame_index", "episode_index", "index", "task_index"]
    hf = json.loads(schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["action"] == {"shape": [25, 4], "dtype": "float32", "_type": "Array2D"}
    assert hf["observation.state"] == {
        "feature": {"dtype": "float32", "_type": "Value"},
        "length": 4,
        "_type": "Sequence",
    }
    assert hf["timestamp"] == {"dtype": "float32", "_type": "Value"}
    assert hf["tracked"] == {"dtype": "bool", "_type": "Value"}
    ext = schema.field("action").metadata
    assert ext[b"ARROW:extension:name"] == b"datasets.features.features.Array2DExtensionType"
    assert json.loads(ext[b"ARROW:extension:metadata"]) == [[25, 4], "float32"]
    state = schema.field("observation.state").type
    assert pa.types.is_fixed_size_list(state) and state.list_size == 4
    t = f.read()
    assert np.stack(t["action"].to_numpy(zero_copy_only=False)[0]).shape == (25, 4)


def _episode(ds: Path, k: int) -> dict[str, np.ndarray]:
    t = pq.read_table(ds / lr.data_path(k))
    out: dict[str, np.ndarray] = {}
    for name in t.column_names:
        col = t[name].combine_chunks()
        if name in ("action", "action.plan"):
            flat = col.flatten().flatten().to_numpy()
            out[name] = flat.reshape(len(col), 25, 4)
        elif name.startswith("observation."):
            out[name] = col.flatten().to_numpy().reshape(len(col), 4)
        else:
            out[name] = col.to_numpy(zero_copy_only=False)
    return out


def test_timestamps_indices_and_tasks(ds: Path) -> None:
    tasks = {t["task_index"]: t["task"] for t in _jsonl(ds / "meta/tasks.jsonl")}
    assert sorted(tasks) == list(range(len(tasks)))
    index = []
    for e in _jsonl(ds / "meta/episodes.jsonl"):
        k = e["episode_index"]
        cols = _episode(ds, k)
        n = e["length"]
        assert cols["timestamp"].dtype == np.float32
        np.testing.assert_array_equal(cols["frame_index"], np.arange(n))
        np.testing.assert_array_equal(cols["timestamp"], (np.arange(n) / 5).astype(np.float32))
        assert (cols["episode_index"] == k).all()
        assert len(set(cols["task_index"])) == 1
        assert tasks[int(cols["task_index"][0])] == e["tasks"][0] == e["spec"]["instruction"]
        index.extend(cols["index"].tolist())
        for key in ("spec", "source", "success", "termination", "steps", "town"):
            assert key in e
        assert e["steps"] == n and e["town"] == e["spec"]["town"]
        assert (e["target_type"], e["distance"]) == (
            e["spec"]["target_type"],
            e["spec"]["distance"],
        )
    assert index == list(range(len(index)))


def test_episode_stats_are_sane_and_recomputable(ds: Path) -> None:
    for line in _jsonl(ds / "meta/episodes_stats.jsonl"):
        k, stats = line["episode_index"], line["stats"]
        assert set(stats) == set(lr.features())
        cols = _episode(ds, k)
        for key, s in stats.items():
            assert set(s) == {"min", "max", "mean", "std", "count"}
            lo, hi, mean = (np.asarray(s[x], dtype=float) for x in ("min", "max", "mean"))
            assert (lo <= mean + 1e-9).all() and (mean <= hi + 1e-9).all()
            assert (np.asarray(s["std"]) >= 0).all()
            if key == "observation.images.cam_high":
                assert np.asarray(s["mean"]).shape == (3, 1, 1)
                assert 0 <= lo.min() and hi.max() <= 1
                assert s["count"] == [min(len(cols["index"]), 100)]
            else:
                ref = array_stats(cols[key])
                for x in ("min", "max", "mean", "std"):
                    np.testing.assert_allclose(s[x], ref[x], rtol=1e-6, atol=1e-9)
                assert s["count"] == [len(cols["index"])]


def test_image_stats_match_lerobots_reduction() -> None:
    frames = np.random.default_rng(1).integers(0, 256, (150, 16, 16, 3), dtype=np.uint8)
    s = image_stats(frames)
    idx = np.round(np.linspace(0, 149, 100)).astype(int)  # LeRobot's sample_indices(150)
    x = np.moveaxis(frames[idx], -1, 1)
    for k, fn in (("min", np.min), ("max", np.max), ("mean", np.mean), ("std", np.std)):
        ref = np.squeeze(fn(x, axis=(0, 2, 3), keepdims=True) / 255.0, axis=0)
        np.testing.assert_allclose(s[k], ref, rtol=1e-12, atol=1e-12)
    assert s["count"].tolist() == [100]


def test_replay_from_the_spec_reproduces_the_episode_bit_for_bit(ds: Path) -> None:
    for e in _jsonl(ds / "meta/episodes.jsonl"):
        k = e["episode_index"]
        again = replay(e["spec"], e["source"])
        cols = _episode(ds, k)
        for ours, theirs in (
            ("state", "observation.state"),
            ("target_pose", "observation.target_pose"),
            ("target_box", "observation.target_box"),
            ("uav_pose", "observation.uav_pose"),
            ("action", "action"),
            ("plan", "action.plan"),
            ("tracked", "tracked"),
        ):
            np.testing.assert_array_equal(again[ours], cols[theirs], err_msg=f"{k} {ours}")
        # The frames before encoding: their statistics, and the same video bytes once encoded.
        stats = {x["episode_index"]: x["stats"] for x in _jsonl(ds / "meta/episodes_stats.jsonl")}
        img = image_stats(again["frames"])
        for x in ("min", "max", "mean", "std"):
            assert img[x].tolist() == stats[k]["observation.images.cam_high"][x]
        video = ds / lr.video_path(k)
        copy = video.with_name("replay.mp4")
        try:
            encode_mp4(again["frames"], copy, 5)
            if copy.read_bytes() != video.read_bytes():  # say which half differs
                same = np.array_equal(decode_mp4(copy), decode_mp4(video))
                where = "the encoder, from equal frames" if same else "the decoded frames"
                pytest.fail(f"episode {k}: the replayed video's bytes differ ({where})")
        finally:
            copy.unlink(missing_ok=True)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="MALLOC_PERTURB_ is glibc's")
def test_the_encoders_bytes_do_not_depend_on_uninitialised_memory(ds: Path, tmp_path: Path) -> None:
    # glibc fills fresh allocations with MALLOC_PERTURB_'s complement: an encoder that reads
    # memory it never wrote gives other bytes under other values. x264's macroblock tree did
    # (every episode here), which once made a replay's video differ from the collected one.
    frames = tmp_path / "frames.npy"
    np.save(frames, decode_mp4(ds / lr.video_path(0)))
    script = (
        "import sys, numpy as np; from uavtrack.data.video import encode_mp4; "
        "encode_mp4(np.load(sys.argv[1]), sys.argv[2], 5)"
    )
    videos = []
    for perturb in ("0", "1", "170"):
        out = tmp_path / f"perturb-{perturb}.mp4"
        env = {**os.environ, "MALLOC_PERTURB_": perturb}
        subprocess.run([sys.executable, "-c", script, frames, out], env=env, check=True)
        videos.append(out.read_bytes())
    assert videos[1] == videos[0] and videos[2] == videos[0]


def test_rows_are_what_the_harness_world_shows_and_the_chunk_it_is_given(ds: Path) -> None:
    from uavtrack import _core

    e = _jsonl(ds / "meta/episodes.jsonl")[1]
    rec = replay(e["spec"], e["source"])
    # The harness's world: 5 ticks per step, images on, no antialiasing (harness._run_loop).
    world = _core.World(json.dumps(e["spec"]), 5, True)
    for t in range(e["length"]):
        obs = world.observation()
        images = world.images()
        assert images is not None and images.shape == (4, 224, 224, 3)
        np.testing.assert_array_equal(images[-1], rec["frames"][t])
        if t >= 1:
            np.testing.assert_array_equal(images[-2], rec["frames"][t - 1])
        np.testing.assert_array_equal(obs["state"], rec["state"][t])
        np.testing.assert_array_equal(obs["target_pose"], rec["target_pose"][t])
        np.testing.assert_array_equal(obs["uav_pose"], rec["uav_pose"][t])
        assert obs["tracked"] == rec["tracked"][t]
        # The grounding label: the harness's box of the target where it is in view, else zeros.
        box, in_view = obs["bbox_policy"], obs["in_fov"] and obs["visible_fraction"] > 0
        want = np.asarray(box if in_view else (0, 0, 0, 0), np.float32)
        np.testing.assert_array_equal(rec["target_box"][t], want, err_msg=f"row {t}")
        world.step(rec["action"][t])
    assert world.done
    # The letterbox: 224x168 of picture centred in black rows.
    assert not rec["frames"][:, :28].any() and not rec["frames"][:, -28:].any()


def test_every_episode_stores_the_clean_experts_plan(ds: Path) -> None:
    sources = {e["episode_index"]: e["source"] for e in _jsonl(ds / "meta/episodes.jsonl")}
    assert "expert" in sources.values() and "perturbed" in sources.values()
    for k, source in sources.items():
        cols = _episode(ds, k)
        action, plan = cols["action"], cols["action.plan"]
        assert not np.array_equal(action, plan), (k, source)
        gap = float(np.abs(action - plan).mean())
        if source == "expert":  # the quantiser moves by at most a step, and keeps the sum
            assert gap < 0.5, (k, gap)
        else:  # the noise: the plan is the clean controller, not the chunk that was flown
            assert gap > 1e-3, (k, gap)


def test_video_frames_are_at_i_over_fps_and_decode_the_history(ds: Path) -> None:
    e = _jsonl(ds / "meta/episodes.jsonl")[1]
    path = ds / lr.video_path(1)
    with av.open(str(path)) as f:
        s = f.streams.video[0]
        pts = [float(fr.pts * s.time_base) for fr in f.decode(s)]
    assert len(pts) == e["length"]
    np.testing.assert_allclose(pts, np.arange(e["length"]) / 5, atol=1e-4)
    frames = replay(e["spec"], e["source"])["frames"]
    # The 4-frame history as delta_timestamps (-0.6, -0.4, -0.2, 0) asks for it at t = 10.
    t = 10
    wanted = [round((t / 5 + d) * 5) for d in (-0.6, -0.4, -0.2, 0.0)]
    assert wanted == [7, 8, 9, 10]
    got = decode_mp4(path, wanted)
    err = np.abs(got.astype(int) - frames[wanted].astype(int)).mean()
    assert err < 4.0, err
    assert np.abs(decode_mp4(path).astype(int) - frames.astype(int)).mean() < 4.0


def test_resume_equals_an_uninterrupted_collection(tmp_path: Path) -> None:
    whole, part = tmp_path / "whole", tmp_path / "part"
    _small(whole)
    _small(part, episodes=2)
    assert json.loads((part / "meta/info.json").read_text())["total_episodes"] == 2
    _small(part, resume=True)
    assert _files(part) == _files(whole)


def test_frames_target_is_a_deterministic_prefix(tmp_path: Path) -> None:
    r = collect(tmp_path / "f", frames=70, horizon=HORIZON, workers=1)
    lengths = [e["length"] for e in _jsonl(tmp_path / "f/meta/episodes.jsonl")]
    assert r["frames"] == sum(lengths) >= 70 and sum(lengths[:-1]) < 70
    collect(tmp_path / "e", episodes=len(lengths), horizon=HORIZON, workers=2)
    a, b = _files(tmp_path / "f"), _files(tmp_path / "e")
    for name in (COLLECT_META, "README.md"):  # they name the requested size
        a.pop(name), b.pop(name)
    assert a == b


class _Boom(RuntimeError):
    pass


def _fail_on(monkeypatch: pytest.MonkeyPatch, call: int, exc: BaseException) -> None:
    real = lr.encode_mp4
    calls = {"n": 0}

    def flaky(frames: np.ndarray, path: Path, fps: int) -> None:
        calls["n"] += 1
        if calls["n"] == call:
            path.write_bytes(b"half a video")  # a partial file, as a crash leaves it
            raise exc
        real(frames, path, fps)

    monkeypatch.setattr(lr, "encode_mp4", flaky)


def _consistent(root: Path) -> int:
    info = json.loads((root / "meta/info.json").read_text())
    n = info["total_episodes"]
    assert len(list((root / "data").rglob("*.parquet"))) == n
    assert len(list((root / "videos").rglob("*.mp4"))) == n
    assert len(_jsonl(root / "meta/episodes.jsonl")) == n
    assert len(_jsonl(root / "meta/episodes_stats.jsonl")) == n
    assert not (root / ".tmp").exists()
    return n


def test_a_crash_mid_episode_leaves_only_complete_episodes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ds"
    _fail_on(monkeypatch, 3, _Boom("killed"))
    with pytest.raises(_Boom):
        _small(out, workers=1)
    assert _consistent(out) == 2
    monkeypatch.undo()
    _small(out, resume=True)
    _small(tmp_path / "whole")
    assert _files(out) == _files(tmp_path / "whole")


def test_a_kill_between_the_files_and_the_commit_mark_is_cut_on_resume(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    _small(out, episodes=3)
    # As a kill after episode 2's files and lines, before info.json, leaves it.
    info = json.loads((out / "meta/info.json").read_text())
    info["total_episodes"] = 2
    (out / "meta/info.json").write_text(json.dumps(info))
    with (out / "meta/episodes.jsonl").open("a") as f:
        f.write('{"episode_index": 3, "tasks": [')  # a line cut mid-write
    _small(out, episodes=2, resume=True)
    assert _consistent(out) == 2
    _small(out, resume=True)
    _small(tmp_path / "whole")
    assert _files(out) == _files(tmp_path / "whole")


def test_a_killed_collection_resumes_to_the_same_bytes(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ds"
    code = (
        "from uavtrack.data import collect; "
        f"collect({str(out)!r}, episodes=40, horizon={HORIZON}, workers=1, "
        "mix='expert=0.5,perturbed=0.5')"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    info = out / "meta/info.json"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if info.exists() and json.loads(info.read_text() or "{}").get("total_episodes", 0) >= 3:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n = json.loads(info.read_text())["total_episodes"]
    assert 3 <= n < 40
    # Every committed episode is whole; at most one more has files past the commit mark.
    assert n <= len(list((out / "data").rglob("*.parquet"))) <= n + 1
    for k in range(n):
        assert pq.read_metadata(out / lr.data_path(k)).num_rows > 0
    m = max(n + 1, 6)
    _small(out, episodes=m, resume=True)
    _small(tmp_path / "whole", episodes=m)
    assert _consistent(out) == m
    assert _files(out) == _files(tmp_path / "whole")


def test_a_full_disk_is_a_clear_error_that_removes_the_partial_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ds"
    _fail_on(monkeypatch, 2, OSError(errno.ENOSPC, "No space left on device", "x.mp4"))
    with pytest.raises(DatasetWriteError, match="no space left on the device.*--resume"):
        _small(out, workers=1)
    assert _consistent(out) == 1
    monkeypatch.undo()
    _fail_on(monkeypatch, 1, OSError(errno.ENOSPC, "No space left on device", "x.mp4"))
    args = ["--episodes", "4", "--horizon", "30", "--mix", "expert=0.5,perturbed=0.5"]
    code = cli.main(["collect", "--out", str(out), *args, "--resume", "--no-progress"])
    assert code == 1 and "no space left" in capsys.readouterr().err
    assert _consistent(out) >= 1  # two encoders: which episode hit the full disk may vary


def test_a_failed_commit_is_undone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "ds"
    real = lr._append_line
    calls = {"n": 0}

    def flaky(path: Path, value: object) -> None:
        if path.name == "episodes.jsonl":
            calls["n"] += 1
            if calls["n"] == 3:
                raise OSError(errno.ENOSPC, "No space left on device", str(path))
        real(path, value)

    monkeypatch.setattr(lr, "_append_line", flaky)
    with pytest.raises(DatasetWriteError, match="2 episodes are committed"):
        _small(out, workers=1)
    assert _consistent(out) == 2
    assert (
        len(_jsonl(out / "meta/tasks.jsonl"))
        == json.loads((out / "meta/info.json").read_text())["total_tasks"]
    )
    monkeypatch.undo()
    _small(out, resume=True)
    _small(tmp_path / "whole")
    assert _files(out) == _files(tmp_path / "whole")


def test_a_non_empty_out_needs_resume_or_overwrite(
    ds: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(DatasetExistsError, match="--resume.*--overwrite"):
        _small(ds)
    code = cli.main(["collect", "--out", str(ds), "--episodes", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and str(ds) in err and "--resume" in err and "--overwrite" in err
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    with pytest.raises(DatasetExistsError, match="no uavtrack collection"):
        _small(other, overwrite=True)
    assert (other / "notes.txt").read_text() == "keep"


def test_overwrite_replaces_a_collection(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    _small(out, episodes=3, seed=5)
    _small(out, overwrite=True)
    _small(tmp_path / "fresh")
    assert _files(out) == _files(tmp_path / "fresh")


def test_resume_with_other_arguments_names_the_difference(ds: Path) -> None:
    with pytest.raises(DatasetMismatchError, match="seed: stored 0, given 1"):
        _small(ds, seed=1, resume=True)
    with pytest.raises(DatasetMismatchError, match="mix"):
        _small(ds, mix="expert=0.25,perturbed=0.75", resume=True)
    with pytest.raises(DatasetMismatchError, match="towns"):
        _small(ds, towns="Town05", resume=True)


def test_a_held_folder_and_unusable_folders_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    with RunLock(out), pytest.raises(RunLockedError, match="another uavtrack collect"):
        _small(out)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(RunFolderError):
        _small(blocker)
    with pytest.raises(RunFolderError):
        _small(blocker / "below")
    assert cli.main(["collect", "--out", str(blocker), "--episodes", "1"]) == 2


def test_arguments_are_checked_before_anything_is_written(tmp_path: Path) -> None:
    out = tmp_path / "never"
    bad: list[dict[str, object]] = [
        {"episodes": 0},
        {"episodes": None},
        {"episodes": 2, "frames": 10},
        {"mix": "expert=0.5"},
        {"mix": "human=1"},
        {"formats": "zarr"},
        {"towns": "Town01"},
        {"towns": list(UNSEEN_TOWNS)},
        {"workers": 0},
        {"seed": -1},
    ]
    for kw in bad:
        with pytest.raises(InvalidParameterError):
            collect(out, **{**SMALL, **kw})
    with pytest.raises(InvalidParameterError):
        _small(out, resume=True, overwrite=True)
    assert not out.exists()
    assert make_config(episodes=1, towns="Town01", allow_unseen=True).towns == ("Town01",)
    assert make_config(episodes=1).towns == SEEN_TOWNS


def test_the_mix_meets_the_ratio_on_every_prefix() -> None:
    assert parse_mix("expert=0.22,perturbed=0.78") == DEFAULT_MIX
    p = Fraction(22, 100)
    experts = 0
    for k in range(1000):
        experts += episode_source(k, DEFAULT_MIX) == "expert"
        assert abs(experts - (k + 1) * p) < 1
    assert experts == 220
    assert {episode_source(k, parse_mix("perturbed=1")) for k in range(50)} == {"perturbed"}
    assert {episode_source(k, parse_mix("expert=1")) for k in range(50)} == {"expert"}


def test_a_mix_with_wander_meets_every_share_and_leaves_the_old_mixes_alone() -> None:
    # Collections from before `wander` keep their identity (a resume compares the mix).
    assert "wander" not in DEFAULT_MIX and "wander" not in parse_mix("expert=1")
    mix = parse_mix("expert=0.1,wander=0.6,perturbed=0.3")
    counts = dict.fromkeys(mix, 0)
    for k in range(1000):
        counts[episode_source(k, mix)] += 1
        for source, share in mix.items():
            assert abs(counts[source] - (k + 1) * share) < 2, (k, counts)
    assert counts == {"expert": 100, "perturbed": 300, "wander": 600}
    assert {episode_source(k, parse_mix("wander=1")) for k in range(50)} == {"wander"}
    with pytest.raises(InvalidParameterError, match="wander"):
        parse_mix("expert=0.5,wandering=0.5")


def test_collected_specs_are_no_suite_episode_and_use_seen_prompts_only() -> None:
    config = make_config(episodes=1, towns="all", allow_unseen=True)
    planned = plan_episodes(config, 0, 150)
    specs = [p["spec"] for p in planned]
    seeds = {s["seed"] for s in specs}
    zero_shot = {p.text for p in zero_shot_prompts()}
    assert not {s["instruction"] for s in specs} & zero_shot
    for suite in ("seen", "unseen", "zero-shot"):
        for e in build_suite(suite, episodes_per_cell=5, protocol=config.protocol):
            assert e.spec not in specs, e.key
            assert e.spec["seed"] not in seeds, e.key
    # All target types and distances, every town.
    cells = {(s["target_type"], s["distance"]) for s in specs}
    assert len(cells) == 6 and {s["town"] for s in specs} == set(config.towns)
    # Episode k's spec depends on k alone, not on where a batch starts.
    assert plan_episodes(config, 37, 3) == planned[37:40]


def test_cli_collects_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    args = ["collect", "--out", str(out), "--horizon", "20", "--no-progress", "--workers", "2"]
    assert cli.main([*args, "--episodes", "2"]) == 0
    assert "2 episodes, 40 frames" in capsys.readouterr().out
    assert cli.main([*args, "--episodes", "3", "--resume"]) == 0
    card = (out / "README.md").read_text()
    assert "--episodes 3 --resume" in card and "| source |" in card and "uavtrack 0." in card
    stored = json.loads((out / COLLECT_META).read_text())
    assert stored["seed"] == 0 and stored["formats"] == ["lerobot"]
    assert cli.main([*args, "--episodes", "3", "--resume", "--seed", "9"]) == 2
    assert cli.main([*args, "--episodes", "1", "--towns", "Town03"]) == 2


def test_cli_format_choices_are_the_writers() -> None:
    assert cli.DATASET_FORMATS == FORMATS


@pytest.mark.slow
def test_a_paper_horizon_collection(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    r = collect(out, episodes=12, workers=os.cpu_count() or 1)
    assert r["episodes"] == 12 and _consistent(out) == 12
    shutil.rmtree(out)


def test_the_servo_source_takes_its_share_and_replays(tmp_path: Path) -> None:
    mix = parse_mix("expert=0.1,perturbed=0.3,wander=0.3,servo=0.3")
    counts = dict.fromkeys(mix, 0)
    for k in range(1000):
        counts[episode_source(k, mix)] += 1
    assert counts == {"expert": 100, "perturbed": 300, "wander": 300, "servo": 300}
    assert "servo" not in parse_mix("expert=0.1,wander=0.9")  # older identities unchanged
    out = tmp_path / "servo"
    collect(out, episodes=2, horizon=8, mix="perturbed=0.5,servo=0.5")
    episodes = _jsonl(out / "meta/episodes.jsonl")
    assert [e["source"] for e in episodes] == ["perturbed", "servo"]
    e = episodes[1]
    again = replay(e["spec"], "servo")
    cols = _episode(out, 1)
    np.testing.assert_array_equal(again["action"], cols["action"])
    np.testing.assert_array_equal(again["plan"], cols["action.plan"])
    assert not np.array_equal(again["action"], replay(e["spec"], "expert")["action"])
