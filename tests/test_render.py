import numpy as np
import pytest

import uavtrack
from uavtrack import _core
from uavtrack.cli import main
from uavtrack.errors import InvalidParameterError


def test_env_observation_has_the_frame_history(vehicle_spec):
    env = uavtrack.TrackingEnv()
    obs, _ = env.reset(options={"spec": vehicle_spec})
    assert obs["images"].shape == (4, 224, 224, 3) and obs["images"].dtype == np.uint8
    # Black frames before t = 3; the newest frame shows the scene.
    assert not obs["images"][:3].any() and obs["images"][3].any()
    frames = [obs["images"][3]]
    for _ in range(3):
        obs, _, _, _, info = env.step(env.expert_action())
        frames.append(obs["images"][3])
        assert 0.0 <= info["pixel_visible_fraction"] <= 1.0
    # The history shifts by one frame per step: t-3 .. t.
    for k in range(4):
        np.testing.assert_array_equal(obs["images"][k], frames[k])
    # The letterbox padding is exactly zero.
    assert not obs["images"][:, :28].any() and not obs["images"][:, 196:].any()


def test_gymnasium_check_env_with_images():
    uavtrack.check_env(uavtrack.TrackingEnv(towns=["Town01"], images=True), seed=2)


def test_render_sizes_buffers_and_determinism(pedestrian_spec):
    world = _core.World(uavtrack.spec_to_json(pedestrian_spec))
    frame = world.render()
    assert frame.shape == (224, 224, 3) and frame.dtype == np.uint8
    native = world.render(native=True)
    assert native.shape == (600, 800, 3)
    np.testing.assert_array_equal(world.render(native=True), native)
    buffers = world.render_buffers(native=True)
    target = world.target_index + 1
    assert (buffers["ids"] == target).sum() > 0, "the target is drawn"
    depth = buffers["depth"][buffers["ids"] == target]
    distance = world.observation()["distance"]
    assert np.isfinite(depth).all() and depth.min() < distance + 2.0
    aa = world.render(native=True, antialias=True)
    assert aa.shape == native.shape and not np.array_equal(aa, native)


def test_night_is_darker_than_noon(vehicle_spec):
    noon = dict(vehicle_spec, weather=dict(vehicle_spec["weather"], sun_altitude_angle=80.0))
    night = dict(vehicle_spec, weather=dict(vehicle_spec["weather"], sun_altitude_angle=-5.0))
    a = _core.World(uavtrack.spec_to_json(noon)).render(native=True).mean()
    b = _core.World(uavtrack.spec_to_json(night)).render(native=True).mean()
    assert b < 0.6 * a, (a, b)


def test_vec_env_renders_all_worlds():
    specs = [uavtrack.sample_spec("Town02", s, "vehicle", "close") for s in range(3)]
    vec = uavtrack.VecEnv(specs, threads=2, images=True)
    vec.reset()
    obs, *_ = vec.step(vec.expert_actions())
    images = vec.images()
    assert images.shape == (3, 4, 224, 224, 3)
    np.testing.assert_array_equal(obs["images"], images)
    single = uavtrack.TrackingEnv()
    single.reset(options={"spec": specs[1]})
    obs, *_ = single.step(single.expert_action())
    np.testing.assert_array_equal(images[1], obs["images"])
    np.testing.assert_array_equal(vec.images([2, 1]), images[[2, 1]])
    with pytest.raises(uavtrack.errors.InvalidParameterError, match="indices"):
        vec.images([3])
    no_images = uavtrack.VecEnv(specs[:1], images=False)
    obs, _ = no_images.reset()
    assert no_images.images() is None and "images" not in obs


def test_topdown_and_cli_render(tmp_path, vehicle_spec):
    world = _core.World(uavtrack.spec_to_json(vehicle_spec))
    top = world.render_topdown(256)
    assert top.shape == (256, 256, 3)
    with pytest.raises(InvalidParameterError, match="size"):
        world.render_topdown(10)
    from PIL import Image

    for extra, size in (
        ([], (224, 224)),
        (["--native"], (800, 600)),
        (["--topdown", "--size", "300"], (300, 300)),
    ):
        out = tmp_path / f"view{len(extra)}.png"
        assert main(["render", "--town", "Town05", "--seed", "3", "--out", str(out), *extra]) == 0
        assert Image.open(out).size == size
