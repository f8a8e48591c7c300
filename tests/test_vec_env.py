"""VecEnv as a gymnasium.vector.VectorEnv over the Rust batch, and the Gymnasium registration."""

import importlib
import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import uavtrack
from uavtrack import _core
from uavtrack.errors import EpisodeNotRunningError, InvalidActionError, InvalidParameterError

# A short success horizon, so that episodes end (truncated) within a few steps.
SHORT = {"horizon": 6}


def hover(n):
    return np.zeros((n, 25, 4), np.float32)


def same_row(batched, single):
    """A batched field's row equals the single step's value: None is NaN in a batch."""
    if single is None:
        return batched is None or bool(np.isnan(np.asarray(batched, dtype=np.float64)).all())
    if isinstance(single, str):
        return batched == single
    return np.array_equal(np.asarray(batched), np.asarray(single, dtype=np.asarray(batched).dtype))


def test_batched_and_single_step_dicts_have_the_same_fields():
    # Images on, so that pixel_visible_fraction is a number; the third world turns on the spot
    # at full yaw rate, so that its target leaves the image and it reports no box.
    specs = [uavtrack.sample_spec("Town02", s, "vehicle", "close") for s in range(3)]
    texts = [uavtrack.spec_to_json(s) for s in specs]
    vec = _core.VecWorld(texts, 2, 5, True)
    singles = [_core.World(t, 5, True) for t in texts]
    pairs = [(vec.observation(), [w.observation() for w in singles])]
    turn = np.zeros((25, 4), np.float32)
    turn[:, 3] = uavtrack.benchmark.env.action_space().high[:, 3]
    for _ in range(25):
        chunks = vec.expert_actions()
        chunks[2] = turn
        # A finished VecWorld world holds its last output; a finished World raises instead.
        outs = [
            w.observation() if w.done else w.step(c) for w, c in zip(singles, chunks, strict=True)
        ]
        pairs.append((vec.step(chunks), outs))
    saw_no_box = False
    for batched, outs in pairs:
        assert set(batched) == set(outs[0])
        for key, column in batched.items():
            assert isinstance(column, np.ndarray) and column.shape[0] == 3, key
            for i, out in enumerate(outs):
                assert same_row(column[i], out[key]), (key, i, column[i], out[key])
        saw_no_box |= any(o["bbox"] is None for o in outs)
    assert saw_no_box, "no step without a box: the NaN rows went untested"
    dtypes = {k: v.dtype for k, v in pairs[-1][0].items()}
    assert dtypes["tracked"] == np.dtype(bool) and dtypes["collision"] == np.dtype(object)
    assert dtypes["uav_pose"] == np.float32 and pairs[-1][0]["bbox"].shape == (3, 4)
    assert dtypes["consecutive_misses"] == np.uint32
    assert pairs[-1][0]["pixel_visible_fraction"].dtype == np.float32


def test_is_a_gymnasium_vector_env():
    env = uavtrack.VecEnv(num_envs=3, towns=["Town02"], images=False)
    single = uavtrack.TrackingEnv(towns=["Town02"], images=False)
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.observation_space == gym.vector.utils.batch_space(single.observation_space, 3)
    assert env.action_space == gym.vector.utils.batch_space(single.action_space, 3)
    with pytest.raises(EpisodeNotRunningError, match="reset"):
        env.step(hover(3))
    obs, infos = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    env.action_space.seed(0)
    obs, rewards, terminations, truncations, infos = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    assert rewards.dtype == np.float64 and rewards.shape == (3,)
    assert terminations.dtype == bool and truncations.dtype == bool
    assert all(infos[f"_{k}"].all() for k in infos if not k.startswith("_"))
    with pytest.raises(InvalidActionError, match=r"\(3, 25, 4\)"):
        env.step(hover(2))
    images = uavtrack.VecEnv(num_envs=2, towns=["Town02"])
    assert images.single_observation_space == uavtrack.TrackingEnv().observation_space
    obs, _ = images.reset(seed=0)
    assert obs["images"].shape == (2, 4, 224, 224, 3) and images.observation_space.contains(obs)
    env.close()
    assert env.closed
    with pytest.raises(EpisodeNotRunningError):
        env.step(hover(3))


def test_matches_gymnasium_sync_vector_env():
    """Gymnasium's own vector env over TrackingEnvs is the reference: same episodes and
    actions give the same observations, rewards, flags and infos, and the same autoreset."""
    n = 3

    def make():
        return uavtrack.TrackingEnv(towns=["Town03"], images=False, **SHORT)

    ref = gym.vector.SyncVectorEnv([make] * n, autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)
    ref_obs, ref_infos = ref.reset(seed=5)
    specs = [e.spec_dict for e in ref.envs]
    vec = uavtrack.VecEnv(specs, images=False, towns=["Town03"], **SHORT)
    obs, infos = vec.reset()
    assert data_equivalence(obs, ref_obs)
    assert set(infos) == set(ref_infos)
    restarted = np.zeros(n, dtype=bool)
    ended_once = False
    for t in range(12):
        actions = vec.expert_actions("perturbed")
        ref_actions = np.stack([e.expert_action("perturbed") for e in ref.envs])
        # The episodes differ once a world has restarted (each draws from its own RNG).
        same = ~restarted
        np.testing.assert_array_equal(actions[same], ref_actions[same])
        actions[1] = 0.0
        ref_actions[1] = 0.0
        got = vec.step(actions)
        want = ref.step(ref_actions)
        # NEXT_STEP: a world that ended at the last step restarts now, reward 0, flags down.
        just = np.asarray(got[4]["step"]) == 0
        np.testing.assert_array_equal(just[same], np.asarray(want[4]["step"])[same] == 0)
        just &= same  # the first restart of each world, where both restart together
        same &= ~just
        for g, w in zip(got[1:4], want[1:4], strict=True):
            np.testing.assert_array_equal(g[same | just], w[same | just])
        assert set(got[4]) == set(want[4])
        for key in ("state", "target_pose"):
            np.testing.assert_array_equal(got[0][key][same], want[0][key][same])
        for key, column in got[4].items():
            for i in np.flatnonzero(same):
                assert same_row(column[i], want[4][key][i]), (t, key, i)
        ended_once |= bool((got[2] | got[3]).any())
        assert not (got[1][just].any() or got[2][just].any() or got[3][just].any())
        restarted |= just
    assert ended_once and restarted.all(), "every world should have ended and restarted"


def test_autoreset_starts_a_new_episode_at_the_next_step():
    env = uavtrack.VecEnv(num_envs=2, towns=["Town01"], images=False, **SHORT)
    env.reset(seed=11)
    first = env.spec_dicts
    for _ in range(SHORT["horizon"] - 1):
        _, _, terminations, truncations, infos = env.step(env.expert_actions())
    assert not (terminations | truncations).any()
    _, rewards, terminations, truncations, infos = env.step(env.expert_actions())
    assert truncations.all() and not terminations.any(), infos["termination"]
    assert list(infos["termination"]) == ["success", "success"] and env.done.all()
    assert [r["steps"] for r in env.results()] == [6, 6]
    obs, rewards, terminations, truncations, infos = env.step(env.expert_actions())
    assert not rewards.any() and not terminations.any() and not truncations.any()
    assert list(infos["step"]) == [0, 0] and not env.done.any()
    second = env.spec_dicts
    assert all(a["seed"] != b["seed"] for a, b in zip(first, second, strict=True))
    assert list(infos["instruction"]) == [s["instruction"] for s in second]
    np.testing.assert_array_equal(obs["target_pose"], env.observation()["target_pose"])
    _, rewards, *_ = env.step(env.expert_actions())
    assert list(env.observation()["step"]) == [1, 1] and rewards.all()


def test_hover_terminates_then_restarts():
    env = uavtrack.VecEnv(num_envs=1, towns=["Town05"], distances=["far"], images=False)
    env.reset(seed=2)
    terminations = np.zeros(1, dtype=bool)
    steps = 0
    while not terminations[0]:
        _, _, terminations, truncations, infos = env.step(hover(1))
        assert not truncations[0]
        steps += 1
        assert steps < 200
    assert infos["termination"][0] == "lost" and infos["consecutive_misses"][0] == 15
    _, reward, terminations, _, infos = env.step(hover(1))
    assert reward[0] == 0.0 and not terminations[0] and infos["step"][0] == 0


def same_bits(a, b):
    """Bit for bit, NaN included (the pickles of equal arrays and dicts are equal)."""
    return pickle.dumps(a) == pickle.dumps(b)


def run(env, seed, steps=20):
    trace = [env.reset(seed=seed)]
    for t in range(steps):
        actions = env.expert_actions("perturbed")
        actions[t % env.num_envs] = 0.0  # a hovering world now and then: some lose the target
        trace.append(env.step(actions))
    return trace, [s["seed"] for s in env.spec_dicts]


def test_same_seed_same_episodes_for_any_thread_count():
    kwargs = {"num_envs": 3, "towns": ["Town01", "Town07"], "images": False, **SHORT}
    a, seeds_a = run(uavtrack.VecEnv(threads=1, **kwargs), seed=21)
    b, seeds_b = run(uavtrack.VecEnv(threads=2, **kwargs), seed=21)
    assert seeds_a == seeds_b
    assert same_bits(a, b)
    c, seeds_c = run(uavtrack.VecEnv(threads=2, **kwargs), seed=22)
    assert seeds_c != seeds_a and not same_bits(a, c)
    # The same env reset with the same seed replays its episodes too.
    env = uavtrack.VecEnv(threads=2, **kwargs)
    run(env, seed=5)
    again, seeds_again = run(env, seed=21)
    assert seeds_again == seeds_a and same_bits(a, again)


def test_reset_specs_and_reset_at():
    specs = [uavtrack.sample_spec("Town01", s, "pedestrian", "suitable") for s in range(2)]
    env = uavtrack.VecEnv(specs, images=False)
    obs, infos = env.reset(seed=1)
    assert [s["seed"] for s in env.spec_dicts] == [s["seed"] for s in specs]
    assert list(infos["instruction"]) == [s["instruction"] for s in specs]
    env.reset(options={"specs": specs[::-1]})
    assert [s["seed"] for s in env.spec_dicts] == [specs[1]["seed"], specs[0]["seed"]]
    with pytest.raises(InvalidParameterError, match=r"1 specs\); expected 2"):
        env.reset(options={"specs": specs[:1]})
    out = env.reset_at(0, specs[1])
    assert out["step"][0] == 0 and env.spec_dicts[0]["seed"] == specs[1]["seed"]
    assert json.loads(env.world.result_json(0))["steps"] == 0


def test_construction_arguments_are_checked():
    spec = uavtrack.sample_spec("Town02", 1, "vehicle", "close")
    cases = [
        ({}, "specs or num_envs"),
        ({"num_envs": 0}, r"num_envs 0.*\[1, "),
        ({"num_envs": True}, "num_envs True"),
        ({"specs": [spec], "num_envs": 2}, "expected len"),
        ({"specs": spec}, "non-empty list of specs"),
        ({"num_envs": 2, "images": 1}, "images 1"),
        ({"num_envs": 2, "towns": ["Nowhere"]}, "towns 'Nowhere'"),
        ({"num_envs": 2, "horizon": -1}, "horizon"),
    ]
    for kwargs, message in cases:
        with pytest.raises(InvalidParameterError, match=message):
            uavtrack.VecEnv(**kwargs)


def test_make_and_make_vec():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(uavtrack)  # a re-import registers nothing twice
        uavtrack.register_envs()
        env = gym.make(uavtrack.ENV_ID, towns=["Town02"], images=False)
        assert isinstance(env.unwrapped, uavtrack.TrackingEnv)
        assert env.unwrapped.towns == ["Town02"] and env.spec.id == "uavtrack/Tracking-v0"
        # No warning about a missing spec (or anything else): the filter above makes any an error.
        check_env(env.unwrapped, skip_render_check=True)
        vec = gym.make_vec(
            uavtrack.ENV_ID,
            num_envs=2,
            vectorization_mode="vector_entry_point",
            towns=["Town02"],
            images=False,
        )
        assert isinstance(vec, uavtrack.VecEnv) and vec.num_envs == 2
        assert vec.spec is not None and vec.spec.id == uavtrack.ENV_ID
        obs, _ = vec.reset(seed=0)
        assert vec.observation_space.contains(obs)
        # The vector entry point is the default vectorization of the id.
        assert isinstance(gym.make_vec(uavtrack.ENV_ID, num_envs=2, images=False), uavtrack.VecEnv)
    assert list(gym.registry).count(uavtrack.ENV_ID) == 1


def test_the_expert_plan_is_its_continuous_chunk_and_leaves_the_flight_alone():
    # Twin worlds fly the same quantised chunks; one also asks for the plan each step. The
    # plan differs from the quantised chunk, but by less than a quantum at the last tick, and
    # asking for it leaves the flight as it is.
    specs = [uavtrack.sample_spec("Town02", s, "vehicle", "close") for s in range(2)]
    a = uavtrack.VecEnv(specs, images=False)
    b = uavtrack.VecEnv(specs, images=False)
    a.reset()
    b.reset()
    for _ in range(10):
        chunk = a.expert_actions()
        plan = b.expert_actions(plan=True)
        assert plan.shape == chunk.shape == (2, 25, 4) and np.isfinite(plan).all()
        assert not np.array_equal(plan, chunk)
        assert np.abs(plan[:, -1, :2] - chunk[:, -1, :2]).max() < 1.35
        oa, *_ = a.step(chunk)
        ob, *_ = b.step(chunk)
        np.testing.assert_array_equal(oa["state"], ob["state"])
