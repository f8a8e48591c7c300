import json

import pytest

import uavtrack
from uavtrack.errors import (
    InvalidParameterError,
    SpecError,
    UavTrackError,
    UnknownTownError,
)


def test_sampling_is_deterministic_and_complete():
    a = uavtrack.sample_spec("Town02", 5, "pedestrian", "far")
    b = uavtrack.sample_spec("Town02", 5, "pedestrian", "far")
    c = uavtrack.sample_spec("Town02", 6, "pedestrian", "far")
    assert a == b
    assert a != c
    for key in ("town", "seed", "target_type", "distance", "instruction", "offset", "weather"):
        assert key in a
    assert a["instruction"].startswith("Track the ")
    assert a["instruction"].endswith(" at a long distance.")
    assert a["protocol"]["start"] == {"scale": 1.0, "origin": "box"}


def test_weather_in_the_papers_ranges():
    ranges = {
        "cloudiness": (0, 35),
        "precipitation": (0, 40),
        "precipitation_deposits": (0, 30),
        "wind_intensity": (0, 10),
        "fog_density": (0, 30),
        "fog_distance": (100, 200),
        "wetness": (0, 10),
        "sun_azimuth_angle": (0, 360),
        "sun_altitude_angle": (-5, 90),
    }
    for seed in range(20):
        w = uavtrack.sample_spec("Town01", seed, "vehicle", "close")["weather"]
        for k, (lo, hi) in ranges.items():
            assert lo <= w[k] <= hi, (k, w[k])


def test_spec_round_trip_and_errors(vehicle_spec):
    text = uavtrack.spec_to_json(vehicle_spec)
    assert json.loads(text) == vehicle_spec
    bad = dict(vehicle_spec, town="Atlantis")
    with pytest.raises(UnknownTownError, match="Town10HD"):
        uavtrack.spec_to_json(bad)
    with pytest.raises(SpecError):
        uavtrack.spec_to_json("{not json")
    bad = json.loads(text)
    bad["weather"]["fog_density"] = 500.0
    with pytest.raises(InvalidParameterError, match="fog_density"):
        uavtrack.spec_to_json(bad)
    bad = json.loads(text)
    bad["target"] = 45  # a pedestrian index for a vehicle spec
    with pytest.raises(InvalidParameterError, match="target_type"):
        uavtrack.spec_to_json(bad)


def test_bad_sampling_arguments():
    with pytest.raises(UnknownTownError):
        uavtrack.sample_spec("Town99", 1, "vehicle", "close")
    with pytest.raises(InvalidParameterError, match="target_type"):
        uavtrack.sample_spec("Town01", 1, "boat", "close")
    with pytest.raises(InvalidParameterError, match="distance"):
        uavtrack.sample_spec("Town01", 1, "vehicle", "medium")
    with pytest.raises(InvalidParameterError, match="tolerance"):
        uavtrack.sample_spec("Town01", 1, "vehicle", "close", tolerance=0)
    with pytest.raises(InvalidParameterError, match="generic_phrase"):
        uavtrack.sample_spec("Town01", 1, "vehicle", "close", generic_phrase=2.0)
    with pytest.raises(UavTrackError):
        uavtrack.sample_spec("Town01", 1, "vehicle", "close", d_min=float("nan"))


def test_resolve_towns_and_grid():
    assert uavtrack.resolve_towns("seen") == ["Town02", "Town05", "Town06", "Town07", "Town10HD"]
    assert uavtrack.resolve_towns("unseen") == ["Town01", "Town03", "Town04"]
    assert len(uavtrack.resolve_towns("all")) == 8
    assert uavtrack.resolve_towns("Town01, Town02") == ["Town01", "Town02"]
    with pytest.raises(UnknownTownError):
        uavtrack.resolve_towns("Town01,Town11")
    grid = uavtrack.episode_grid(["Town01", "Town02"], ["vehicle"], ["close", "far"], 3, seed=1)
    assert len(grid) == 6
    assert [g["town"] for g in grid[:3]] == ["Town01", "Town02", "Town01"]
    assert grid == uavtrack.episode_grid(["Town01", "Town02"], ["vehicle"], ["close", "far"], 3, 1)
    with pytest.raises(InvalidParameterError):
        uavtrack.episode_grid(["Town01"], episodes_per_cell=0)


def _episodes_with_lookalikes(distractors: str) -> int:
    count = 0
    for seed in range(15):
        spec = uavtrack.sample_spec(
            "Town03", seed, "vehicle", "close", generic_phrase=0.0, distractors=distractors
        )
        env = uavtrack.TrackingEnv()
        env.reset(options={"spec": spec})
        attrs = json.loads(env.world.actor_attributes_json())
        assert attrs[spec["target"]]["phrase"] == spec["phrase"]
        others = [a for i, a in enumerate(attrs) if i != spec["target"]]
        count += any(a["phrase"] == spec["phrase"] for a in others)
    return count


def test_lookalikes_are_rare_only_under_suppression():
    # The paper's random distractors often share the target's phrase; ours suppress them.
    distinct, random = _episodes_with_lookalikes("distinct"), _episodes_with_lookalikes("random")
    assert distinct <= 5, f"{distinct} of 15 episodes have a look-alike"
    assert random > distinct + 3, (random, distinct)
