"""The training readers: what they serve equals what was recorded, as the harness feeds it."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from uavtrack.benchmark.env import TrackingEnv
from uavtrack.data import Hdf5Reader, LeRobotReader, collect, open_dataset, replay
from uavtrack.data import hdf5 as h5
from uavtrack.data import lerobot as lr
from uavtrack.data.reader import _to_numpy
from uavtrack.data.video import decode_mp4, encode_mp4
from uavtrack.errors import DatasetReadError

HORIZON = 30
# The collection branch's documented codec error: a mean absolute error of 1.6 of 255.
MAE_MAX = 2.5


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reader") / "ds"
    collect(
        out,
        episodes=3,
        horizon=HORIZON,
        workers=2,
        mix="expert=0.5,perturbed=0.5",
        formats="lerobot,hdf5",
    )
    return out


@pytest.fixture(scope="module")
def recorded(ds: Path) -> list[dict]:
    """Each episode replayed from its stored spec and source: the recorder's arrays."""
    eps = [json.loads(x) for x in (ds / lr.EPISODES_PATH).read_text().splitlines()]
    return [replay(e["spec"], e["source"]) for e in eps]


@pytest.fixture(scope="module")
def reader(ds: Path) -> LeRobotReader:
    return LeRobotReader(ds)


def test_rows_equal_the_recording_bit_for_bit(reader: LeRobotReader, recorded: list) -> None:
    assert reader.num_episodes == len(recorded)
    assert len(reader) == sum(r["tracked"].shape[0] for r in recorded)
    names = {
        "state": "state",
        "actions": "action",
        "plan": "plan",
        "target_pose": "target_pose",
        "target_box": "target_box",
        "uav_pose": "uav_pose",
    }
    for k, rec in enumerate(recorded):
        rows = reader.episode_rows(k)
        batch = reader.batch(list(rows))
        for ours, theirs in names.items():
            assert batch[ours].dtype == np.float32
            assert batch[ours].tobytes() == rec[theirs].astype(np.float32).tobytes(), ours
        assert (batch["tracked"] == rec["tracked"].astype(bool)).all()
        assert (batch["frame_index"] == np.arange(len(rows))).all()
        assert (batch["episode_index"] == k).all()
        assert (batch["index"] == np.asarray(rows)).all()
        item = reader[rows[-1]]
        assert item["instruction"] == rec["spec"]["instruction"]
        assert item["actions"].shape == (25, 4) and item["state"].shape == (4,)
        assert item["state"].tobytes() == rec["state"][-1].tobytes()


def test_frames_are_the_mp4s_decoded_and_within_the_codec_error(
    ds: Path, reader: LeRobotReader, recorded: list
) -> None:
    for k, rec in enumerate(recorded):
        frames = reader.episode_frames(k)
        assert frames.dtype == np.uint8 and frames.shape == rec["frames"].shape
        # The same pixels as the collect branch's own decoder of the same file...
        assert np.array_equal(frames, decode_mp4(ds / lr.video_path(k)))
        # ...and the recorder's frames up to the lossy codec (H.264 CRF 23), not bit for bit.
        err = np.abs(frames.astype(np.int16) - rec["frames"].astype(np.int16))
        assert err.mean() < MAE_MAX, err.mean()
        assert not np.array_equal(frames, rec["frames"])  # lossy: a check that can fail


def test_history_is_black_before_t3_and_the_last_four_frames_after(
    reader: LeRobotReader,
) -> None:
    for k in range(reader.num_episodes):
        frames = reader.episode_frames(k)
        for t, i in enumerate(reader.episode_rows(k)):
            s = reader[i]
            assert s["images"].shape == (4, 224, 224, 3) and s["images"].dtype == np.uint8
            pad = max(0, 3 - t)
            assert (s["image_is_pad"] == (np.arange(4) < pad)).all()
            assert not s["images"][:pad].any()
            assert np.array_equal(s["images"][pad:], frames[max(0, t - 3) : t + 1])
            assert s["frame_index"] == t and s["episode_index"] == k


def test_history_equals_the_harness_observation(ds: Path, reader: LeRobotReader) -> None:
    """Stepping the env with the stored chunks: the env's own history is black where ours is."""
    ep = json.loads((ds / lr.EPISODES_PATH).read_text().splitlines()[1])
    rows = reader.episode_rows(1)
    rec = replay(ep["spec"], ep["source"])
    env = TrackingEnv()
    obs, _ = env.reset(options={"spec": ep["spec"]})
    for t, i in enumerate(rows):
        s = reader[i]
        assert obs["state"].tobytes() == s["state"].tobytes()
        assert obs["target_pose"].tobytes() == s["target_pose"].tobytes()
        black = ~obs["images"].reshape(4, -1).any(axis=1)
        assert (black[s["image_is_pad"]]).all()
        assert np.array_equal(obs["images"][s["image_is_pad"]], s["images"][s["image_is_pad"]])
        # The unpadded frames are the recorder's frames t-3..t exactly (before encoding).
        lo = max(0, t - 3)
        assert np.array_equal(obs["images"][~s["image_is_pad"]], rec["frames"][lo : t + 1])
        if t + 1 < len(rows):
            obs, *_ = env.step(s["actions"])


def test_episode_and_window_modes_serve_the_same_pixels(ds: Path, reader: LeRobotReader) -> None:
    window = LeRobotReader(ds, video_mode="window")
    assert window.frames.mode == "window" and reader.frames.mode == "episode"
    for i in range(len(reader)):
        assert np.array_equal(window[i]["images"], reader[i]["images"]), i
    window.close()


def test_random_access_order_and_cache_eviction_change_nothing(
    ds: Path, reader: LeRobotReader
) -> None:
    order = np.random.default_rng(7).permutation(len(reader))
    # A cache of one episode: every switch of episode evicts and decodes again.
    one = LeRobotReader(ds, video_mode="episode", cache_bytes=HORIZON * 224 * 224 * 3)
    shuffled = {int(i): one[int(i)] for i in order}
    assert one.frames.decoded_episodes > reader.num_episodes
    assert not one.episode_frames(0).flags.writeable  # the cache cannot be changed through it
    assert one.frames.cached_bytes <= HORIZON * 224 * 224 * 3
    for i in range(len(reader)):
        a, b = shuffled[i], reader[i]
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), (i, key)


def test_batch_and_sample_stack_the_items(reader: LeRobotReader) -> None:
    idx = [5, 0, len(reader) - 1, 5, -1]
    b = reader.batch(idx)
    assert b["images"].shape == (5, 4, 224, 224, 3) and b["actions"].shape == (5, 25, 4)
    for n, i in enumerate(idx):
        s = reader[i]
        assert np.array_equal(b["images"][n], s["images"])
        assert np.array_equal(b["actions"][n], s["actions"])
        assert b["instruction"][n] == s["instruction"]
    a = reader.sample(8, np.random.default_rng(3))
    c = reader.sample(8, np.random.default_rng(3))
    assert np.array_equal(a["index"], c["index"]) and np.array_equal(a["images"], c["images"])


def test_a_pickled_reader_starts_with_empty_caches(reader: LeRobotReader) -> None:
    reader[0]
    copy = pickle.loads(pickle.dumps(reader))
    assert copy.frames.cached_bytes == 0
    assert np.array_equal(copy[40]["images"], reader[40]["images"])


def test_bad_indices(reader: LeRobotReader) -> None:
    with pytest.raises(IndexError):
        reader[len(reader)]
    with pytest.raises(IndexError):
        reader[-len(reader) - 1]
    with pytest.raises(TypeError):
        reader[1.0]  # type: ignore[index]
    assert reader[-1]["index"] == len(reader) - 1


class _Array2D(pa.ExtensionType):
    """Stands in for ``datasets``' Array2D extension type, registered where it is imported."""

    def __init__(self) -> None:
        super().__init__(pa.list_(pa.list_(pa.float32())), "test.Array2D")

    def __arrow_ext_serialize__(self) -> bytes:
        return b""

    @classmethod
    def __arrow_ext_deserialize__(cls, storage_type: pa.DataType, serialized: bytes) -> _Array2D:
        return cls()


def test_columns_of_an_extension_type_read_as_their_storage() -> None:
    values = np.arange(2 * 25 * 4, dtype=np.float32).reshape(2, 25, 4)
    storage = pa.array(values.tolist(), type=pa.list_(pa.list_(pa.float32())))
    col = pa.chunked_array([pa.ExtensionArray.from_storage(_Array2D(), storage)])
    got = _to_numpy(col, "float32", (25, 4), "test")
    assert got.dtype == np.float32 and np.array_equal(got, values)
    ragged = pa.array([[[1.0]] * 25] * 2, type=pa.list_(pa.list_(pa.float32())))
    with pytest.raises(DatasetReadError, match="rows not all of shape"):
        _to_numpy(pa.chunked_array([ragged]), "float32", (25, 4), "test")


def _copy(ds: Path, tmp_path: Path) -> Path:
    out = tmp_path / "copy"
    shutil.copytree(ds, out)
    return out


def test_a_folder_that_is_not_a_dataset(tmp_path: Path) -> None:
    with pytest.raises(DatasetReadError, match="not a folder"):
        LeRobotReader(tmp_path / "nothing")
    with pytest.raises(DatasetReadError, match=r"meta/info\.json is missing"):
        open_dataset(tmp_path)


def test_another_codebase_version(ds: Path, tmp_path: Path) -> None:
    out = _copy(ds, tmp_path)
    info = json.loads((out / lr.INFO_PATH).read_text())
    info["codebase_version"] = "v3.0"
    (out / lr.INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(DatasetReadError, match=r"codebase_version 'v3\.0'.*'v2\.1'"):
        LeRobotReader(out)


@pytest.mark.parametrize("which", ["parquet", "video", "tasks"])
def test_a_missing_file_is_named(ds: Path, tmp_path: Path, which: str) -> None:
    out = _copy(ds, tmp_path)
    rel = {"parquet": lr.data_path(2), "video": lr.video_path(2), "tasks": lr.TASKS_PATH}[which]
    (out / rel).unlink()
    with pytest.raises(DatasetReadError, match=rel.replace(".", r"\.")):
        LeRobotReader(out)


def test_counts_that_disagree_with_info_json(ds: Path, tmp_path: Path) -> None:
    out = _copy(ds, tmp_path)
    info = json.loads((out / lr.INFO_PATH).read_text())
    info["total_frames"] += 1
    (out / lr.INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(DatasetReadError, match="total_frames"):
        LeRobotReader(out)
    info["total_frames"] -= 1
    info["total_episodes"] = 2  # an episode past the commit mark is not served
    info["total_frames"] -= len(LeRobotReader(ds).episode_rows(2))
    (out / lr.INFO_PATH).write_text(json.dumps(info))
    assert LeRobotReader(out).num_episodes == 2
    lines = (out / lr.EPISODES_PATH).read_text().splitlines()
    (out / lr.EPISODES_PATH).write_text(lines[0] + "\n")
    with pytest.raises(DatasetReadError, match="1 episodes, meta/info.json says total_episodes 2"):
        LeRobotReader(out)


def test_a_video_shorter_than_its_episode(ds: Path, tmp_path: Path) -> None:
    out = _copy(ds, tmp_path)
    path = out / lr.video_path(1)
    encode_mp4(decode_mp4(path)[:-2], path, lr.FPS)
    for mode in ("episode", "window"):
        r = LeRobotReader(out, video_mode=mode)  # type: ignore[arg-type]
        last = r.episode_rows(1)[-1]
        with pytest.raises(DatasetReadError, match=f"{lr.video_path(1)}.*frames"):
            r[last]


# ---- HDF5: the same samples, lossless frames -----------------------------------------------


@pytest.fixture(scope="module")
def hdf5(ds: Path) -> Hdf5Reader:
    return Hdf5Reader(ds)


def test_hdf5_rows_and_frames_equal_the_recording_bit_for_bit(
    hdf5: Hdf5Reader, recorded: list
) -> None:
    assert hdf5.num_episodes == len(recorded)
    for k, rec in enumerate(recorded):
        b = hdf5.batch(list(hdf5.episode_rows(k)))
        for ours, theirs in (("state", "state"), ("actions", "action"), ("plan", "plan")):
            assert b[ours].tobytes() == rec[theirs].tobytes(), ours
        assert b["target_pose"].tobytes() == rec["target_pose"].tobytes()
        assert b["uav_pose"].tobytes() == rec["uav_pose"].tobytes()
        assert b["target_box"].tobytes() == rec["target_box"].tobytes()
        assert (b["tracked"] == rec["tracked"].astype(bool)).all()
        assert np.array_equal(hdf5.episode_frames(k), rec["frames"])  # lossless
        for t in range(rec["frames"].shape[0]):
            want = np.zeros((4, 224, 224, 3), np.uint8)
            lo = max(0, t - 3)
            want[4 - (t - lo + 1) :] = rec["frames"][lo : t + 1]
            assert np.array_equal(b["images"][t], want), (k, t)


def test_hdf5_history_equals_the_files_own_history_datasets(ds: Path, hdf5: Hdf5Reader) -> None:
    import h5py

    with h5py.File(h5.episode_path(ds, 2), "r") as f:
        imgs = f["Observations/Images"]
        lags = [imgs[f"frame(i-{lag})"][()] for lag in (3, 2, 1)] + [imgs["cam_high"][()]]
    for t, i in enumerate(hdf5.episode_rows(2)):
        s = hdf5[i]
        for j in range(4):
            assert np.array_equal(s["images"][j], lags[j][t]), (t, j)


def test_both_formats_serve_the_same_samples(reader: LeRobotReader, hdf5: Hdf5Reader) -> None:
    assert len(reader) == len(hdf5) and reader.tasks == hdf5.tasks
    for i in range(len(reader)):
        a, b = reader[i], hdf5[i]
        assert a.keys() == b.keys()
        for key in a:
            if key == "images":  # the video is lossy, the HDF5 file is not
                err = np.abs(a[key].astype(np.int16) - b[key].astype(np.int16))
                assert err.mean() < MAE_MAX
                assert not a[key][a["image_is_pad"]].any() and not b[key][b["image_is_pad"]].any()
            else:
                assert np.array_equal(a[key], b[key]), (i, key)


def test_open_dataset_picks_the_format(ds: Path, tmp_path: Path) -> None:
    assert isinstance(open_dataset(ds), LeRobotReader)
    assert isinstance(open_dataset(ds, format="hdf5"), Hdf5Reader)
    only = tmp_path / "only-hdf5"
    shutil.copytree(ds / h5.FOLDER, only / h5.FOLDER)
    assert isinstance(open_dataset(only), Hdf5Reader)
    with pytest.raises(ValueError, match="format 'csv'"):
        open_dataset(ds, format="csv")


def test_hdf5_files_without_the_target_box_read_all_or_none(ds: Path, tmp_path: Path) -> None:
    import h5py

    out = tmp_path / "old"
    shutil.copytree(ds / h5.FOLDER, out / h5.FOLDER)
    paths = sorted((out / h5.FOLDER).glob("episode_*.hdf5"))
    with h5py.File(paths[0], "a") as f:
        del f["TargetBox"]
    with pytest.raises(DatasetReadError, match=r"TargetBox is in \d+ of the \d+ episode files"):
        Hdf5Reader(out)
    for path in paths[1:]:  # a collection written before the column: served without it
        with h5py.File(path, "a") as f:
            del f["TargetBox"]
    old = Hdf5Reader(out)
    assert "target_box" not in old[0] and "target_pose" in old[0]


def test_hdf5_errors_name_the_file(ds: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetReadError, match=r"hdf5/episode_0\.hdf5 is missing"):
        Hdf5Reader(tmp_path)
    out = tmp_path / "c"
    shutil.copytree(ds / h5.FOLDER, out / h5.FOLDER)
    (out / h5.FOLDER / "episode_1.hdf5").unlink()  # episodes 0 .. k-1 with files: only 0
    assert Hdf5Reader(out).num_episodes == 1
    import h5py

    with h5py.File(h5.episode_path(out, 0), "a") as f:
        f.attrs["schema"] = "other/9"
    with pytest.raises(DatasetReadError, match="schema 'other/9'"):
        Hdf5Reader(out)
