import numpy as np
import pytest

import uavtrack
from uavtrack.errors import InvalidParameterError, UnknownTownError


def test_town_geometry_arrays():
    t = uavtrack.Town("Town04", roads="carla")
    assert t.name == "Town04" and not t.seen and t.roads_source == "carla"
    x0, y0, x1, y1 = t.bounds
    assert x1 > x0 and y1 > y0
    buildings, obstacles = t.buildings(), t.obstacles()
    assert buildings.shape[1] == 9 and obstacles.shape[1] == 6
    assert (buildings[:, 5] > 0).all()
    assert t.collider_count() >= 1 + len(buildings) + len(obstacles)
    paths, classes = t.lanes()
    assert len(paths) == len(classes) > 100 and all(p.shape[1] == 2 for p in paths)
    assert (classes == 2).any(), "Town04 has a highway loop"
    inside = np.concatenate(paths)
    assert ((inside >= [x0, y0]) & (inside <= [x1, y1])).all(), "lanes lie within the bounds"
    # CARLA's towns have no grid: its roads and crossings are the procedural source's arrays.
    assert t.roads().shape == (0, 8) and len(t.nodes()) > 16
    with pytest.raises(UnknownTownError):
        uavtrack.Town("Springfield", roads="carla")


def test_the_procedural_grid_is_still_there():
    assert uavtrack.Town("Town04").roads_source == "carla", "the presets' source"
    t = uavtrack.Town("Town04", roads="procedural")
    assert t.roads_source == "procedural"
    roads = t.roads()
    assert roads.shape[1] == 8 and (roads[:, 7] == 2).any(), "a highway ring"
    assert t.crossings().shape[1] == 4 and len(t.nodes()) == 16
    paths, classes = t.lanes()
    assert all(p.shape == (2, 2) for p in paths) and (classes == 2).any()
    with pytest.raises(InvalidParameterError, match="expected one of carla, procedural"):
        uavtrack.Town("Town04", roads="osm")


@pytest.mark.parametrize("roads", ["carla", "procedural"])
def test_towns_have_distinct_character(roads):
    towns = {n: uavtrack.Town(n, roads=roads) for n in uavtrack.ALL_TOWNS}
    heights = {n: t.buildings()[:, 5].mean() * 2 for n, t in towns.items()}
    assert heights["Town10HD"] > 2 * heights["Town07"]
    sizes = {n: np.ptp(np.array(t.bounds).reshape(2, 2), axis=0).prod() for n, t in towns.items()}
    assert sizes["Town02"] < sizes["Town06"]


def test_camera_model_and_projection():
    cam = uavtrack.camera_model()
    assert (cam["width"], cam["height"], cam["hfov_deg"]) == (800, 600, 135.0)
    assert cam["letterbox_content"] == (224, 168) and cam["letterbox_offset"] == (0.0, 28.0)
    uav = [5.0, 5.0, 10.0, 0.0]
    # A point on the optical axis (15 deg down) projects to the image centre.
    d = 20.0
    axis = [5.0 + d * np.cos(np.radians(15)), 5.0, 9.5 - d * np.sin(np.radians(15))]
    behind = [-10.0, 5.0, 9.5]
    out = uavtrack.project_points(uav, np.array([axis, behind], dtype=np.float32))
    np.testing.assert_allclose(out["native"][0], [400, 300], atol=0.05)
    np.testing.assert_allclose(out["policy"][0], [112, 112], atol=0.05)
    np.testing.assert_allclose(out["camera"][0], [0, 0, d], atol=1e-3)
    assert out["in_image"].tolist() == [True, False]
    assert np.isnan(out["native"][1]).all()


def test_relative_pose_of_known_points():
    # Target 10 m north of a UAV facing north, turned 90 deg left of it.
    p = uavtrack.relative_pose([0, 0, 5, np.pi / 2], [0, 10, 1, np.pi])
    np.testing.assert_allclose(p, [10, 0, -4, np.pi / 2], atol=1e-5)
