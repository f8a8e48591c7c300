"""Gymnasium-compatible environments over the Rust world.

:class:`TrackingEnv` runs one episode at a time; :class:`VecEnv` steps N worlds together in
Rust (rayon, GIL released) through the same code path.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core
from .checks import THREADS_MAX, check_bool, check_int, check_names
from .errors import EpisodeNotRunningError, InvalidActionError, InvalidParameterError
from .protocol import (
    CHUNK_LEN,
    HISTORY_FRAMES,
    MAX_HORIZONTAL_STEP_M,
    MAX_VERTICAL_STEP_M,
    MAX_YAW_STEP_DEG,
    POLICY_FRAME,
    STATE_DIM,
    TARGET_POSE_DIM,
    TICKS_PER_STEP,
)
from .specs import ALL_TOWNS, DISTANCES, TARGET_TYPES, Spec, sample_spec, spec_to_json

_MAX_STEP = np.array(
    [
        MAX_HORIZONTAL_STEP_M,
        MAX_HORIZONTAL_STEP_M,
        MAX_VERTICAL_STEP_M,
        np.deg2rad(MAX_YAW_STEP_DEG),
    ],
    dtype=np.float32,
)


def action_space() -> spaces.Box:
    """The chunk of 25 egocentric displacements ``[dx, dy, dz, dyaw]`` (m, rad).

    The bounds are what the UAV can reach: tick ``i`` is at most ``i`` per-tick limits away.
    """
    reach = np.arange(1, CHUNK_LEN + 1, dtype=np.float32)[:, None] * _MAX_STEP[None, :]
    reach[:, 3] = np.minimum(reach[:, 3], np.pi)
    return spaces.Box(low=-reach, high=reach, dtype=np.float32)


IMAGES_SHAPE: tuple[int, int, int, int] = (HISTORY_FRAMES, POLICY_FRAME, POLICY_FRAME, 3)


def observation_space(images: bool = True) -> spaces.Dict:
    """The observation: ``state`` = S_t, ``target_pose`` = P_t and, with images, ``images``.

    ``images`` holds the frames t-3 .. t of the policy camera (uint8, black before t = 3).
    """
    big = np.float32(1e4)
    parts: dict[str, spaces.Space] = {
        "state": spaces.Box(-big, big, shape=(STATE_DIM,), dtype=np.float32),
        "target_pose": spaces.Box(-big, big, shape=(TARGET_POSE_DIM,), dtype=np.float32),
    }
    if images:
        parts["images"] = spaces.Box(0, 255, shape=IMAGES_SHAPE, dtype=np.uint8)
    return spaces.Dict(parts)


def as_actions(actions: Any, lead: tuple[int, ...] = ()) -> np.ndarray:
    """Validates an action chunk and returns it as float32, naming what is wrong otherwise.

    Raises:
        InvalidActionError: not a float array of shape ``lead + (25, 4)``.
    """
    expected = lead + (CHUNK_LEN, 4)
    try:
        arr = np.asarray(actions)
    except Exception as e:  # ragged lists and the like
        raise InvalidActionError(f"actions must be an array of shape {expected}; got {e}") from e
    if arr.dtype.kind not in "fiu":
        raise InvalidActionError(
            f"actions must be a float array of shape {expected}; got dtype {arr.dtype}"
        )
    if arr.shape != expected:
        raise InvalidActionError(f"actions must have shape {expected}; got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _obs(out: dict[str, Any], world: _core.World) -> dict[str, np.ndarray]:
    obs = {"state": out["state"], "target_pose": out["target_pose"]}
    images = world.images()
    if images is not None:
        obs["images"] = images
    return obs


class TrackingEnv(gym.Env):
    """One UAV tracking one target in a procedural town.

    ``reset(seed=..., options={"spec": spec})`` starts the episode `spec` (a dict or JSON from
    :func:`uavtrack.sample_spec`); without a spec one is sampled from the env's town, target
    types and distances. ``step(actions)`` executes the first 5 ticks of a ``(25, 4)`` chunk.
    The reward is 1 for a tracked step; ``terminated`` marks a fatal failure or a collision,
    ``truncated`` the success horizon.

    Args:
        towns: Towns to sample episodes in when no spec is given.
        target_types: Target types to sample from.
        distances: Distance categories to sample from.
        ticks_per_step: Control ticks per observation (5 at 25 Hz).
        images: Render the camera (the ``images`` key); off, the env steps about 10x faster.
        antialias: 2x2 supersampling of the camera frames.
        **spec_options: Passed to :func:`uavtrack.sample_spec` (horizon, tolerance, ...).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        towns: Sequence[str] = ("Town05",),
        target_types: Sequence[str] = TARGET_TYPES,
        distances: Sequence[str] = DISTANCES,
        ticks_per_step: int = TICKS_PER_STEP,
        images: bool = True,
        antialias: bool = False,
        **spec_options: Any,
    ) -> None:
        super().__init__()
        self.images = check_bool("images", images)
        self.antialias = check_bool("antialias", antialias)
        # Names are checked here, not at the first reset.
        self.towns = check_names("towns", towns, ALL_TOWNS)
        self.target_types = check_names("target_types", target_types, TARGET_TYPES)
        self.distances = check_names("distances", distances, DISTANCES)
        self.ticks_per_step = check_int("ticks_per_step", ticks_per_step, 1, CHUNK_LEN)
        self.spec_options = spec_options
        self.action_space = action_space()
        self.observation_space = observation_space(self.images)
        self._world: _core.World | None = None

    def _sample(self) -> Spec:
        rng = self.np_random
        town = self.towns[int(rng.integers(len(self.towns)))]
        target = self.target_types[int(rng.integers(len(self.target_types)))]
        distance = self.distances[int(rng.integers(len(self.distances)))]
        seed = int(rng.integers(0, 2**62))
        return sample_spec(town, seed, target, distance, **self.spec_options)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Starts an episode; returns the first observation and info."""
        super().reset(seed=seed)
        spec = (options or {}).get("spec")
        text = spec_to_json(spec) if spec is not None else json.dumps(self._sample())
        self._world = _core.World(text, self.ticks_per_step, self.images, self.antialias)
        out = self._world.observation()
        return _obs(out, self._world), self._info(out)

    def _info(self, out: dict[str, Any]) -> dict[str, Any]:
        info = dict(out)
        info["instruction"] = self.instruction
        return info

    @property
    def world(self) -> _core.World:
        """The running world; raises if `reset` was not called."""
        if self._world is None:
            raise EpisodeNotRunningError("call reset() before using the environment")
        return self._world

    @property
    def spec_dict(self) -> Spec:
        """The current episode's spec."""
        return json.loads(self.world.spec_json)

    @property
    def instruction(self) -> str:
        """The episode's language instruction."""
        return self.spec_dict["instruction"]

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Executes an action chunk; returns (obs, reward, terminated, truncated, info).

        Raises:
            InvalidActionError: wrong shape or dtype. NaN or Inf values are not an error:
                they are an invalid control (untracked step, the UAV holds its pose).
            EpisodeNotRunningError: the episode has ended; call reset.
        """
        out = self.world.step(as_actions(action))
        terminated = out["termination"] in ("lost", "collision")
        truncated = out["termination"] == "success"
        return _obs(out, self.world), float(out["tracked"]), terminated, truncated, self._info(out)

    def render_camera(self, native: bool = False) -> np.ndarray:
        """The camera view now: uint8 [224, 224, 3], or [600, 800, 3] with `native`."""
        return self.world.render(native, self.antialias)

    def expert_action(self, mode: str = "expert") -> np.ndarray:
        """The privileged expert's chunk (``"expert"`` or ``"perturbed"``)."""
        return self.world.expert_action(mode)

    def result(self) -> dict[str, Any]:
        """The episode's score so far (final once the episode is done)."""
        return json.loads(self.world.result_json())


class VecEnv:
    """N worlds stepped together in Rust.

    Finished worlds hold their last output until :meth:`reset_at` starts a new episode there.

    Args:
        specs: One spec per world.
        threads: Rayon worker threads; 0 uses all cores. Results do not depend on it.
        ticks_per_step: Control ticks per observation.
        images: Render every world's camera after each step (in parallel, GIL released).
    """

    def __init__(
        self,
        specs: Sequence[Spec | str],
        threads: int = 0,
        ticks_per_step: int = TICKS_PER_STEP,
        images: bool = False,
    ):
        if isinstance(specs, (str, dict)) or len(specs) == 0:
            raise InvalidParameterError(
                f"invalid specs ({type(specs).__name__}); expected a non-empty list of specs "
                "(dicts or JSON)"
            )
        threads = check_int("threads", threads, 0, THREADS_MAX)
        ticks_per_step = check_int("ticks_per_step", ticks_per_step, 1, CHUNK_LEN)
        images = check_bool("images", images)
        texts = [spec_to_json(s) for s in specs]
        self._world = _core.VecWorld(texts, threads, ticks_per_step, images)
        self.num_envs = len(specs)
        self.single_action_space = action_space()
        self.single_observation_space = observation_space(images)

    def images(self, indices: Sequence[int] | None = None) -> np.ndarray | None:
        """The frame histories of the worlds at `indices` (default all).

        Returns:
            uint8 ``(K, 4, 224, 224, 3)``, or None without images.
        """
        return self._world.images(None if indices is None else list(indices))

    def observation(self) -> dict[str, Any]:
        """The latest outputs of all worlds, stacked."""
        return self._world.observation()

    def step(self, actions: Any) -> dict[str, Any]:
        """Steps every running world; `actions` is float32 ``(N, 25, 4)``."""
        return self._world.step(as_actions(actions, (self.num_envs,)))

    def expert_actions(self, mode: str = "expert") -> np.ndarray:
        """The expert's chunks for all worlds, ``(N, 25, 4)``."""
        return self._world.expert_actions(mode)

    def reset_at(self, index: int, spec: Spec | str) -> dict[str, Any]:
        """Starts a new episode in world `index`."""
        index = check_int("index", index, 0, self.num_envs - 1)
        return self._world.reset(index, spec_to_json(spec))

    def results(self) -> list[dict[str, Any]]:
        """Each world's episode result."""
        return [json.loads(r) for r in self._world.results_json()]

    @property
    def done(self) -> np.ndarray:
        """Which worlds have finished."""
        return self._world.observation()["done"]


def check_env(env: TrackingEnv, seed: int = 0) -> None:
    """Self-check of an env: Gymnasium's checker, determinism and bad-input handling.

    Raises:
        AssertionError: with the check that failed.
    """
    from gymnasium.utils.env_checker import check_env as gym_check

    gym_check(env, skip_render_check=True)
    obs_a, info_a = env.reset(seed=seed)
    spec = env.spec_dict
    trace_a = [env.step(env.expert_action())[0]["target_pose"] for _ in range(5)]
    obs_b, _ = env.reset(seed=seed, options={"spec": spec})
    trace_b = [env.step(env.expert_action())[0]["target_pose"] for _ in range(5)]
    assert np.array_equal(obs_a["target_pose"], obs_b["target_pose"]), "reset is not reproducible"
    same = all(np.array_equal(a, b) for a, b in zip(trace_a, trace_b, strict=True))
    assert same, "steps are not reproducible"
    assert env.observation_space.contains(obs_a), "observation outside observation_space"
    try:
        env.step(np.zeros((3, 4), dtype=np.float32))
    except InvalidActionError:
        pass
    else:  # pragma: no cover - the check itself failing
        raise AssertionError("a wrong action shape was accepted")
    _, _, _, _, info = env.step(np.full((CHUNK_LEN, 4), np.nan, dtype=np.float32))
    assert not info["valid_control"] and not info["tracked"], "NaN actions must be invalid control"
