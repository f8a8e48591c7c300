"""The per-episode measures: episodes.jsonl, summary.json, the slices tables, video outlines."""

import csv
import itertools
import json

import numpy as np
import pytest
from PIL import Image

import uavtrack
from uavtrack import _core
from uavtrack.benchmark.measure_tables import slices_sr_table, slices_table
from uavtrack.benchmark.plots import OUTLINE_COLOR, OUTLINE_MARGIN, EpisodeVideo
from uavtrack.benchmark.results import build_summary

MEASURES = (
    "mean_tracked_distance",
    "in_band_share",
    "target_px_height",
    "target_px_width",
    "target_mean_speed",
    "lookalikes",
    "lookalikes_visible_at_start",
)
SMALL = {"targets": ["vehicle", "pedestrian"], "distances": ["close"], "episodes_per_cell": 1}
_KEYS = itertools.count()


@pytest.fixture(scope="module")
def expert_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return uavtrack.evaluate("expert", "seen", out=out, videos=1, progress=False, **SMALL)


def _magenta(img: np.ndarray) -> np.ndarray:
    return np.all(img == OUTLINE_COLOR, axis=-1)


def test_world_result_measures_match_its_steps(vehicle_spec):
    world = _core.World(json.dumps(vehicle_spec))
    tracked, px_h, px_w, path = [], [], [], 0.0
    before = np.asarray(world.observation()["target_world_pose"][:3], np.float64)
    for _ in range(80):
        out = world.step(world.expert_action())
        now = np.asarray(out["target_world_pose"][:3], np.float64)
        path += float(np.linalg.norm(now - before))
        before = now
        if out["tracked"]:
            tracked.append(out["distance"])
            x0, y0, x1, y1 = out["bbox_policy"]
            # The policy-frame box is the native one scaled by 224 / 800, 28 rows down.
            nx0, ny0, nx1, ny1 = out["bbox"]
            assert x0 == pytest.approx(nx0 * 0.28, abs=1e-3)
            assert y1 == pytest.approx(ny1 * 0.28 + 28, abs=1e-3)
            px_h.append(y1 - y0)
            px_w.append(x1 - x0)
    r = json.loads(world.result_json())
    assert len(tracked) > 40
    assert r["mean_tracked_distance"] == pytest.approx(np.mean(tracked), rel=1e-5)
    assert r["target_px_height"] == pytest.approx(np.mean(px_h), rel=1e-4)
    assert r["target_px_width"] == pytest.approx(np.mean(px_w), rel=1e-4)
    assert r["target_mean_speed"] == pytest.approx(path / (80 * 0.2), rel=1e-4)
    # "At a suitable distance" for a vehicle: the band is [25, 35] m.
    in_band = np.mean([25.0 <= d <= 35.0 for d in tracked])
    assert r["in_band_share"] == pytest.approx(in_band)
    attrs = json.loads(world.actor_attributes_json())
    me = attrs[world.target_index]
    if vehicle_spec["phrase"] == "vehicle":  # a plain instruction: every other vehicle
        others = [a["kind"] != "pedestrian" for a in attrs]
    else:
        others = [a["phrase"] == me["phrase"] for a in attrs]
    same = sum(others) - 1
    assert r["lookalikes"] == same
    assert 0 <= r["lookalikes_visible_at_start"] <= same


def test_episode_lines_carry_the_measures(expert_run):
    lines = (expert_run.run_dir / "episodes.jsonl").read_text().splitlines()
    bounds = {"vehicle": 25.0, "pedestrian": 10.0}
    for e in map(json.loads, lines):
        assert set(MEASURES) <= set(e), sorted(e)
        assert 0 < e["mean_tracked_distance"] <= bounds[e["target_type"]]
        # Close is the band [0, bound]: every tracked step of a close episode is in it.
        assert e["in_band_share"] == 1.0
        assert 0 < e["target_px_height"] <= 224 and 0 < e["target_px_width"] <= 224
        assert e["target_mean_speed"] >= 0.0
        assert isinstance(e["lookalikes"], int)


def test_summary_has_means_per_cell_and_sr_by_slice(expert_run):
    summary = json.loads((expert_run.run_dir / "summary.json").read_text())
    eps = {e["target_type"]: e for e in expert_run.episodes}
    cell = summary["measures"]["by_cell"]["vehicle/close"]
    assert cell["episodes"] == cell["tracked_episodes"] == 1
    for k in MEASURES:
        assert cell[k] == pytest.approx(eps["vehicle"][k])
    overall = summary["measures"]["overall"]
    both = [eps[t]["mean_tracked_distance"] for t in eps]
    assert overall["mean_tracked_distance"] == pytest.approx(np.mean(both))
    assert summary["speed_bins"] == {
        "vehicle": ["<6", "6-8", "8-10", ">=10"],
        "pedestrian": ["<1.2", "1.2-1.4", ">=1.4"],
    }
    for key in ("by_speed", "by_lookalikes", "by_lookalikes_visible"):
        assert sum(a["episodes"] for a in summary[key].values()) == 2, key
        assert all("sr_ci" in a and "atf_ci" in a for a in summary[key].values())
    look = "any" if eps["vehicle"]["lookalikes"] else "none"
    assert summary["by_lookalikes"][f"vehicle/{look}"]["episodes"] == 1
    json.dumps(summary, allow_nan=False)


def test_evaluate_writes_the_slices_tables(expert_run):
    tables = expert_run.run_dir / "tables"
    for name in ("slices", "slices_sr"):
        for ext in ("md", "csv", "tex"):
            assert (tables / f"{name}.{ext}").stat().st_size > 0
    rows = list(csv.DictReader((tables / "slices.csv").open()))
    assert [(r["target"], r["distance"]) for r in rows] == [
        ("vehicle", "close"),
        ("pedestrian", "close"),
        ("all", "all"),
    ]
    veh = expert_run.summary["measures"]["by_cell"]["vehicle/close"]
    assert float(rows[0]["mean_tracked_distance_m"]) == pytest.approx(veh["mean_tracked_distance"])
    assert float(rows[0]["in_band_percent"]) == pytest.approx(100.0)
    sr_rows = list(csv.DictReader((tables / "slices_sr.csv").open()))
    speed = [r for r in sr_rows if r["target"] == "vehicle" and r["slice"] == "speed"]
    assert [r["value"] for r in speed] == ["<6", "6-8", "8-10", ">=10"]
    assert sum(int(r["episodes"]) for r in speed) == 1
    assert "Distance, band, target size" in expert_run.markdown()


def _episode(target, distance, success, **measures):
    base = {
        "town": "Town02",
        "seed": 0,
        "target_type": target,
        "distance": distance,
        "instruction": "",
        "steps": 500,
        "tracked_steps": 500 if success else 0,
        "success": success,
        "termination": "success" if success else "lost",
        "collision": False,
        "invalid_controls": 0,
        "key": f"seen/{next(_KEYS):05d}",
    }
    return base | measures


def _summary(episodes):
    run = {"policy": {"name": "m"}, "suite": "seen", "keys": [e["key"] for e in episodes]}
    return build_summary(run, episodes, [])


def test_a_policy_that_ignores_the_distance_word_shows_in_the_slices_table():
    far = {"lookalikes": 2, "lookalikes_visible_at_start": 1, "target_mean_speed": 9.0}
    episodes = [
        # Tracked all along, but at 20 m for a "long distance" (band 35-40 m): never in band.
        _episode(
            "vehicle",
            "far",
            True,
            mean_tracked_distance=20.0,
            in_band_share=0.0,
            target_px_height=4.0,
            target_px_width=9.0,
            **far,
        ),
        _episode(
            "vehicle",
            "far",
            True,
            mean_tracked_distance=38.0,
            in_band_share=1.0,
            target_px_height=2.0,
            target_px_width=5.0,
            **far,
        ),
        # Never tracked: no distance, band or size.
        _episode(
            "vehicle",
            "far",
            False,
            mean_tracked_distance=None,
            in_band_share=None,
            target_px_height=None,
            target_px_width=None,
            lookalikes=0,
            lookalikes_visible_at_start=0,
            target_mean_speed=2.0,
        ),
        # A line from before the measures existed.
        _episode("pedestrian", "close", False),
    ]
    summary = _summary(episodes)
    table = slices_table([("m", summary)])
    rows = {r[1]: r for r in table.rows}
    assert rows["Veh. far"][2:] == [
        "3",
        "2",
        "29.0",
        "50.0",
        "3.0 x 7.0",
        "6.67",
        "1.33 / 0.67",
        "66.7",
    ]
    assert rows["Ped. close"][2:] == ["1", "0", "-", "-", "-", "-", "- / -", "-"]
    assert "35-40 m" in table.note
    assert (
        "vehicles <6, 6-8, 8-10, >=10; pedestrians <1.2" in slices_sr_table([("m", summary)]).note
    )
    assert "nan" not in table.csv().lower()
    sr = {(r[1], r[2]): r for r in slices_sr_table([("m", summary)]).rows}
    assert sr[("Veh.", "speed 8-10 m/s")][3:5] == ["2", "100.00 [34, 100]"]
    assert sr[("Veh.", "speed <6 m/s")][3:5] == ["1", "0.00 [0, 80]"]
    assert sr[("Veh.", "speed 6-8 m/s")][3:5] == ["0", "-"]
    assert sr[("Veh.", "look-alikes in scene: none")][3] == "1"
    assert sr[("Veh.", "look-alikes visible at start: any")][3] == "2"
    # The old pedestrian line has no speed or look-alikes: it is in no slice.
    assert sr[("Ped.", "look-alikes in scene: none")][3:5] == ["0", "-"]
    json.dumps(summary, allow_nan=False)


def test_summaries_without_measures_get_no_slices_tables():
    from uavtrack.benchmark.results import summary_tables

    old = {"suite": "seen", "by_cell": {}, "by_town_cell": {}}
    names = [t.name for t in summary_tables([("paper", old)])]
    assert "slices" not in names and "slices_sr" not in names


def _frame_of(gif, k=0):
    im = Image.open(gif)
    im.seek(k)
    return np.asarray(im.convert("RGB"))


@pytest.mark.parametrize("outline", [True, False])
def test_the_video_outlines_the_targets_box(tmp_path, outline):
    frame = np.full((224, 224, 3), 90, np.uint8)
    frame[100:130, 60:200] = (200, 40, 40)  # something besides grey to quantise
    video = EpisodeVideo("Track the red vehicle at a long distance.", outline=outline)
    box = (100.3, 60.2, 104.6, 62.9)  # a target of about 4 x 3 px
    video.add(frame, 0, {"bbox_policy": box, "tracked": True, "distance": 38.0})
    video.add(frame, 1, {"bbox_policy": None, "tracked": False, "distance": 41.0})
    path = video.save(tmp_path / "v.gif")
    img = _frame_of(path, 0)
    m = OUTLINE_MARGIN
    x0, x1 = 100 - m, 105 + m
    y0, y1 = 60 - m + 20, 63 + m + 20  # 20 rows of header above the frame
    edges = [img[y0, x0 : x1 + 1], img[y1, x0 : x1 + 1], img[y0 : y1 + 1, x0], img[y0 : y1 + 1, x1]]
    if outline:
        assert all(_magenta(e).all() for e in edges)
        # The target itself stays visible inside the outline, and nothing else is outlined.
        assert not _magenta(img[y0 + 1 : y1, x0 + 1 : x1]).any()
        assert _magenta(img).sum() == 2 * (x1 - x0 + 1) + 2 * (y1 - y0 - 1)
    else:
        assert not _magenta(img).any()
    assert not _magenta(_frame_of(path, 1)).any()  # no box, no outline


def test_evaluate_videos_outline_the_target(expert_run):
    key = expert_run.episodes[0]["key"]
    gif = expert_run.run_dir / "videos" / (key.replace("/", "_") + ".gif")
    spec = next(e.spec for e in uavtrack.build_suite("seen", **SMALL) if e.key == key)
    start = _core.World(json.dumps(spec)).observation()
    x0, y0, _, _ = start["bbox_policy"]
    img = _frame_of(gif, 0)
    corner = (int(np.floor(y0)) - OUTLINE_MARGIN + 20, max(0, int(np.floor(x0)) - OUTLINE_MARGIN))
    assert _magenta(img)[corner]
    assert _magenta(img).sum() >= 8


def test_no_outline_flag(tmp_path):
    from uavtrack import cli

    one = ["--targets", "pedestrian", "--distances", "close", "--episodes-per-cell", "1"]
    args = ["evaluate", "expert", "--out", str(tmp_path), "--videos", "1", "--no-progress"]
    assert cli.main([*args, *one, "--no-outline"]) == 0
    (gif,) = (tmp_path / "expert-seen" / "videos").glob("*.gif")
    im = Image.open(gif)
    for k in range(0, im.n_frames, 25):
        assert not _magenta(_frame_of(gif, k)).any()
