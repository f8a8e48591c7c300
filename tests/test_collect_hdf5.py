"""uavtrack collect --format hdf5: the paper's per-episode layout beside LeRobot v2.1."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from uavtrack import cli
from uavtrack.data import collect, replay
from uavtrack.data import hdf5 as h5
from uavtrack.data import lerobot as lr

SMALL = {
    "episodes": 4,
    "horizon": 30,
    "workers": 2,
    "mix": "expert=0.5,perturbed=0.5",
    "formats": "lerobot,hdf5",
}


def _small(out: Path, **kw: object) -> dict:
    return collect(out, **{**SMALL, **kw})


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("collect_hdf5") / "ds"
    _small(out)
    return out


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def test_schema_attributes_and_storage(ds: Path) -> None:
    files = sorted((ds / "hdf5").glob("*.hdf5"))
    assert [f.name for f in files] == [f"episode_{k}.hdf5" for k in range(4)]
    episodes = [json.loads(x) for x in (ds / "meta/episodes.jsonl").read_text().splitlines()]
    with h5py.File(files[1], "r") as f:
        n = episodes[1]["length"]
        cam = f["Observations/Images/cam_high"]
        assert cam.shape == (n, 224, 224, 3) and cam.dtype == np.uint8
        assert cam.chunks == (1, 224, 224, 3) and cam.compression == "gzip"
        for lag in (1, 2, 3):
            d = f[f"Observations/Images/frame(i-{lag})"]
            assert d.shape == cam.shape and d.is_virtual
        shapes = {"State": (n, 4), "Action": (n, 25, 4), "ActionPlan": (n, 25, 4)}
        shapes |= {"TargetPose": (n, 4), "UAVPose": (n, 4), "Tracked": (n,), "Prompts": (n,)}
        for name, shape in shapes.items():
            assert f[name].shape == shape, name
        assert f["State"].dtype == np.float32 and f["Tracked"].dtype == bool
        assert f["Prompts"][0].decode() == episodes[1]["spec"]["instruction"]
        a = f.attrs
        assert a["schema"] == h5.SCHEMA and a["fps"] == 5 and a["episode_index"] == 1
        assert json.loads(a["spec"]) == episodes[1]["spec"]
        assert a["source"] == episodes[1]["source"] and a["steps"] == n


def test_history_frames_are_the_harness_history(ds: Path) -> None:
    with h5py.File(ds / "hdf5/episode_2.hdf5", "r") as f:
        cam = f["Observations/Images/cam_high"][:]
        for lag in (1, 2, 3):
            hist = f[f"Observations/Images/frame(i-{lag})"][:]
            np.testing.assert_array_equal(hist[lag:], cam[:-lag])
            assert not hist[:lag].any()  # black before the episode had the frame


def test_hdf5_round_trips_the_lerobot_columns_and_the_exact_frames(ds: Path) -> None:
    episodes = [json.loads(x) for x in (ds / "meta/episodes.jsonl").read_text().splitlines()]
    for e in episodes:
        k = e["episode_index"]
        t = pq.read_table(ds / lr.data_path(k))
        with h5py.File(h5.episode_path(ds, k), "r") as f:
            state = t["observation.state"].combine_chunks().flatten().to_numpy()
            np.testing.assert_array_equal(f["State"][:].ravel(), state)
            action = t["action"].combine_chunks().flatten().flatten().to_numpy()
            np.testing.assert_array_equal(f["Action"][:].ravel(), action)
            plan = t["action.plan"].combine_chunks().flatten().flatten().to_numpy()
            np.testing.assert_array_equal(f["ActionPlan"][:].ravel(), plan)
            np.testing.assert_array_equal(f["Tracked"][:], t["tracked"].to_numpy())
            # Lossless: the stored frames are the rendered ones, bit for bit.
            frames = replay(e["spec"], e["source"])["frames"]
            np.testing.assert_array_equal(f["Observations/Images/cam_high"][:], frames)
        assert h5.read_summary(h5.episode_path(ds, k))["length"] == e["length"]


def test_resume_with_both_formats_equals_uninterrupted(tmp_path: Path) -> None:
    whole, part = tmp_path / "whole", tmp_path / "part"
    _small(whole)
    _small(part, episodes=2)
    # A kill after episode 2's HDF5 file was renamed, before the LeRobot episode committed.
    shutil.copy(whole / "hdf5/episode_2.hdf5", part / "hdf5/episode_2.hdf5")
    _small(part, resume=True)
    assert _files(part) == _files(whole)


def test_an_hdf5_only_collection_resumes_from_its_files(tmp_path: Path) -> None:
    out, whole = tmp_path / "ds", tmp_path / "whole"
    _small(out, episodes=2, formats="hdf5")
    assert sorted(p.name for p in out.iterdir()) == [".lock", "README.md", "hdf5", "meta"]
    (out / "hdf5/episode_3.hdf5").write_bytes(b"left past a gap")
    _small(out, formats="hdf5", resume=True)
    _small(whole, formats="hdf5")
    assert _files(out) == _files(whole)
    assert cli.main(["collect", "--out", str(tmp_path / "c"), "--episodes", "1",
                     "--horizon", "10", "--format", "hdf5", "--no-progress"]) == 0  # fmt: skip
