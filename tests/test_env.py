import json

import numpy as np
import pytest

import uavtrack
from uavtrack.errors import EpisodeNotRunningError, InvalidActionError, UavTrackError


def test_gymnasium_checker_and_self_check():
    uavtrack.check_env(uavtrack.TrackingEnv(towns=["Town02"]), seed=4)


def test_reset_step_contract(vehicle_spec):
    env = uavtrack.TrackingEnv()
    obs, info = env.reset(options={"spec": vehicle_spec})
    assert set(obs) == {"state", "target_pose", "images"}
    assert obs["state"].dtype == np.float32 and obs["state"].shape == (4,)
    assert info["instruction"] == vehicle_spec["instruction"]
    assert info["step"] == 0
    # The target starts ahead of the UAV, below it, inside the category's 35 m.
    dx, dy, dz, _ = obs["target_pose"]
    assert dx > 0 and dz < 0 and np.hypot(np.hypot(dx, dy), dz) <= 35.0
    assert info["tracked"] and info["in_fov"] and info["distance"] > 0, "the start is in view"
    rewards = []
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(env.expert_action())
        assert not terminated and not truncated
        rewards.append(reward)
    assert sum(rewards) >= 8, rewards
    for key in ("visible_fraction", "in_fov", "distance", "consecutive_misses", "uav_pose"):
        assert key in info


def _target_x_in_view(mode: str, seeds: range, steps: int) -> tuple[np.ndarray, float]:
    """The target's box centre across the policy's 224-px frame under an expert mode, and
    the share of steps tracked."""
    xs, tracked = [], []
    for seed in seeds:
        env = uavtrack.TrackingEnv(towns=["Town05", "Town02"], images=False)
        _, info = env.reset(seed=seed)
        for _ in range(steps):
            _, reward, terminated, truncated, info = env.step(env.expert_action(mode))
            tracked.append(reward)
            if info["bbox_policy"] is not None:
                xs.append(0.5 * (info["bbox_policy"][0] + info["bbox_policy"][2]))
            if terminated or truncated:
                break
    return np.array(xs), float(np.mean(tracked))


def test_the_wandering_expert_shows_the_target_off_centre():
    # What the mode is for: the perturbed expert keeps the target near the image centre, so
    # its collection teaches nothing of turning toward a target that drifted.
    perturbed, _ = _target_x_in_view("perturbed", range(4), 150)
    wander, tracked = _target_x_in_view("wander", range(4), 150)
    assert wander.std() > 3 * perturbed.std(), (wander.std(), perturbed.std())
    assert np.mean(np.abs(wander - 112) > 30) > 0.15
    assert tracked > 0.8, "the drift keeps the target in the tracking window mostly"


def test_same_seed_same_episode():
    a, b = uavtrack.TrackingEnv(towns=["Town06"]), uavtrack.TrackingEnv(towns=["Town06"])
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    assert a.spec_dict == b.spec_dict
    np.testing.assert_array_equal(oa["target_pose"], ob["target_pose"])
    for _ in range(30):
        ra = a.step(a.expert_action("perturbed"))
        rb = b.step(b.expert_action("perturbed"))
        np.testing.assert_array_equal(ra[4]["uav_pose"], rb[4]["uav_pose"])
        np.testing.assert_array_equal(ra[0]["state"], rb[0]["state"])


def test_bad_actions_raise_named_errors(vehicle_spec):
    env = uavtrack.TrackingEnv()
    env.reset(options={"spec": vehicle_spec})
    with pytest.raises(InvalidActionError, match=r"shape \(25, 4\).*\(24, 4\)"):
        env.step(np.zeros((24, 4), dtype=np.float32))
    with pytest.raises(InvalidActionError, match="dtype"):
        env.step(np.zeros((25, 4), dtype=np.complex64))
    with pytest.raises(InvalidActionError, match="dtype"):
        env.step([["a"] * 4] * 25)
    with pytest.raises(InvalidActionError):
        env.step([[0.0, 1.0], [2.0]])
    # The raw binding checks too, and the errors are ValueErrors as well.
    with pytest.raises(ValueError, match="float32"):
        env.world.step(np.zeros((25, 4), dtype=np.float64))
    with pytest.raises(InvalidActionError, match="numpy"):
        env.world.step([[0.0] * 4] * 25)
    # Nothing above advanced the episode.
    assert env.world.steps == 0


def test_nan_is_invalid_control_and_the_episode_goes_on(vehicle_spec):
    env = uavtrack.TrackingEnv()
    env.reset(options={"spec": vehicle_spec})
    before = env.world.observation()["uav_pose"]
    actions = env.expert_action()
    actions[2, 1] = np.inf
    _, reward, terminated, _, info = env.step(actions)
    assert not info["valid_control"] and reward == 0.0 and not terminated
    np.testing.assert_array_equal(info["uav_pose"], before)
    _, reward, _, _, info = env.step(env.expert_action())
    assert info["valid_control"]
    assert env.result()["invalid_controls"] == 1


def test_float64_and_int_actions_are_accepted(vehicle_spec):
    env = uavtrack.TrackingEnv()
    env.reset(options={"spec": vehicle_spec})
    env.step(env.expert_action().astype(np.float64))
    env.step(np.zeros((25, 4), dtype=np.int64))
    assert env.world.steps == 2


def test_hover_loses_the_target_then_step_raises(vehicle_spec):
    env = uavtrack.TrackingEnv()
    env.reset(options={"spec": vehicle_spec})
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros((25, 4), np.float32))
        steps += 1
    assert terminated and info["termination"] == "lost"
    assert info["consecutive_misses"] == 15
    assert 0 < env.result()["tracked_steps"] <= steps - 15
    with pytest.raises(EpisodeNotRunningError, match="reset"):
        env.step(np.zeros((25, 4), np.float32))


def test_env_before_reset_and_bad_arguments():
    env = uavtrack.TrackingEnv()
    with pytest.raises(EpisodeNotRunningError):
        env.step(np.zeros((25, 4), np.float32))
    with pytest.raises(UavTrackError):
        uavtrack.TrackingEnv(target_types=["boat"])
    with pytest.raises(UavTrackError):
        uavtrack.TrackingEnv(distances=[])
    with pytest.raises(UavTrackError):
        env.reset(options={"spec": {"town": "Town01"}})
    with pytest.raises(UavTrackError, match="mode"):
        env.reset(seed=1)
        env.expert_action("reckless")


def test_vec_env_matches_single_envs():
    specs = [uavtrack.sample_spec("Town07", s, "vehicle", "far") for s in range(3)]
    singles = [uavtrack.TrackingEnv() for _ in specs]
    for env, spec in zip(singles, specs, strict=True):
        env.reset(options={"spec": spec})
    vec = uavtrack.VecEnv(specs, threads=2)
    vec.reset()
    ended = np.zeros(3, dtype=bool)
    for _ in range(40):
        chunks = vec.expert_actions("perturbed")
        single_chunks = np.stack([e.expert_action("perturbed") for e in singles])
        np.testing.assert_array_equal(chunks[~ended], single_chunks[~ended])
        obs, rewards, terminations, truncations, infos = vec.step(chunks)
        for i, env in enumerate(singles):
            if ended[i]:
                continue
            o, reward, terminated, truncated, info = env.step(single_chunks[i])
            np.testing.assert_array_equal(infos["uav_pose"][i], info["uav_pose"])
            np.testing.assert_array_equal(obs["images"][i], o["images"])
            assert infos["tracked"][i] == info["tracked"] and rewards[i] == reward
            assert (terminations[i], truncations[i]) == (terminated, truncated)
            assert infos["instruction"][i] == info["instruction"]
            ended[i] = terminated or truncated
            if ended[i]:  # the result before the autoreset replaces the episode
                assert vec.results()[i] == env.result()
    with pytest.raises(InvalidActionError, match=r"\(3, 25, 4\)"):
        vec.step(np.zeros((2, 25, 4), np.float32))
    results = vec.results()
    assert [json.loads(vec.world.result_json(i)) for i in range(3)] == results
    if not ended[1]:
        assert results[1] == singles[1].result()
    with pytest.raises(uavtrack.errors.InvalidParameterError, match="index"):
        vec.world.result_json(3)


def test_vec_env_thread_count_does_not_matter():
    specs = [uavtrack.sample_spec("Town01", s, "pedestrian", "suitable") for s in range(4)]
    a = uavtrack.VecEnv(specs, threads=1, images=False)
    b = uavtrack.VecEnv(specs, threads=2, images=False)
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(60):
        oa = a.step(a.expert_actions("perturbed"))
        ob = b.step(b.expert_actions("perturbed"))
        np.testing.assert_array_equal(oa[4]["uav_pose"], ob[4]["uav_pose"])
    assert a.results() == b.results()
    out = a.reset_at(0, specs[1])
    assert out["step"][0] == 0


def test_core_calls_release_the_gil(vehicle_spec):
    import threading
    import time

    from uavtrack import _core

    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        # The spinner's own rate while the main thread sleeps (time.sleep releases the GIL).
        before = counter[0]
        t0 = time.perf_counter()
        time.sleep(0.3)
        rate = (counter[0] - before) / (time.perf_counter() - t0)
        # One long call straight into Rust, its inputs prepared beforehand, so that no Python
        # work of a wrapper lies inside the window. A held GIL would let the spinner run only
        # for a switch interval or two (5 ms each) at the ends of the call.
        texts = [uavtrack.spec_to_json(vehicle_spec)] * 48
        before = counter[0]
        t0 = time.perf_counter()
        _core.run_builtin(texts, "expert", 1)
        elapsed = time.perf_counter() - t0
        during = counter[0] - before
    finally:
        stop.set()
        t.join()
    assert elapsed > 0.3, f"the call took only {elapsed:.3f} s; the test needs a longer one"
    # Released, the spinner keeps a fair share of its rate (less on busy cores); held, it
    # gets a switch interval or two: 0.004 of its rate over a 1 s call when enter_core was
    # made to keep the GIL, against about 1.0 with the release.
    share = during / (rate * elapsed)
    assert share > 0.15, f"the spinner ran at {share:.3f} of its rate during the core call"


def test_world_parameters_are_checked(vehicle_spec):
    from uavtrack import _core
    from uavtrack.errors import InvalidParameterError

    text = uavtrack.spec_to_json(vehicle_spec)
    with pytest.raises(InvalidParameterError, match="ticks_per_step"):
        _core.World(text, 0)
    with pytest.raises(InvalidParameterError, match="ticks_per_step"):
        uavtrack.VecEnv([vehicle_spec], ticks_per_step=26)
    with pytest.raises(InvalidParameterError):
        uavtrack.VecEnv([])
    with pytest.raises(InvalidParameterError, match="policy"):
        uavtrack.run_builtin([vehicle_spec], "teleport")


def test_ticks_per_step_is_configurable(vehicle_spec):
    fast, slow = uavtrack.TrackingEnv(ticks_per_step=1), uavtrack.TrackingEnv(ticks_per_step=5)
    for env in (fast, slow):
        env.reset(options={"spec": vehicle_spec})
    moved = []
    for env in (fast, slow):
        start = env.world.observation()["target_world_pose"]
        _, _, _, _, info = env.step(np.zeros((25, 4), np.float32))
        moved.append(np.linalg.norm(info["target_world_pose"][:2] - start[:2]))
    assert moved[1] == pytest.approx(5 * moved[0], rel=0.2)
