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

from .. import _core
from ..checks import THREADS_MAX, check_bool, check_int, check_names
from ..errors import (
    EpisodeNotRunningError,
    InvalidActionError,
    InvalidParameterError,
    SamplingError,
)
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


def _sample(
    rng: np.random.Generator,
    towns: Sequence[str],
    target_types: Sequence[str],
    distances: Sequence[str],
    spec_options: dict[str, Any],
) -> Spec:
    """An episode drawn from `rng`: town, target type and distance, then the spec's seed."""
    town = towns[int(rng.integers(len(towns)))]
    target = target_types[int(rng.integers(len(target_types)))]
    distance = distances[int(rng.integers(len(distances)))]
    seed = int(rng.integers(0, 2**62))
    return sample_spec(town, seed, target, distance, **spec_options)


def _outcome(termination: Any) -> tuple[Any, Any]:
    """(terminated, truncated) from termination names, a str or an array of them.

    A fatal failure (``lost``) or a collision terminates; the success horizon truncates.
    """
    return (termination == "lost") | (termination == "collision"), termination == "success"


def _obs(out: dict[str, Any], world: _core.World) -> dict[str, np.ndarray]:
    obs = {"state": out["state"], "target_pose": out["target_pose"]}
    images = world.images()
    if images is not None:
        obs["images"] = images
    return obs


class TrackingEnv(gym.Env):
    """One UAV tracking one target in one of the eight towns.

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
        return _sample(
            self.np_random, self.towns, self.target_types, self.distances, self.spec_options
        )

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
        terminated, truncated = _outcome(out["termination"])
        return _obs(out, self.world), float(out["tracked"]), terminated, truncated, self._info(out)

    def render_camera(self, native: bool = False) -> np.ndarray:
        """The camera view now: uint8 [224, 224, 3], or [600, 800, 3] with `native`."""
        return self.world.render(native, self.antialias)

    def expert_action(self, mode: str = "expert") -> np.ndarray:
        """The privileged expert's chunk (``"expert"``, ``"perturbed"`` or ``"wander"``)."""
        return self.world.expert_action(mode)

    def result(self) -> dict[str, Any]:
        """The episode's score so far (final once the episode is done)."""
        return json.loads(self.world.result_json())


NUM_ENVS_MAX = 4096


def _spec_texts(name: str, specs: Any) -> list[str]:
    """Specs (dicts or JSON) as JSON texts, each validated by the core.

    Raises:
        InvalidParameterError: not a non-empty list of specs.
    """
    if isinstance(specs, (str, dict)) or not isinstance(specs, Sequence) or len(specs) == 0:
        raise InvalidParameterError(
            f"invalid {name} ({type(specs).__name__}); expected a non-empty list of specs "
            "(dicts or JSON)"
        )
    return [spec_to_json(s) for s in specs]


class VecEnv(gym.vector.VectorEnv):
    """N worlds stepped together in Rust: a ``gymnasium.vector.VectorEnv``.

    The observations, rewards, ``terminated`` and ``truncated`` of world ``i`` are those of a
    :class:`TrackingEnv` given the same episode and actions, stacked along a leading axis;
    ``infos`` holds every field of the step output stacked the same way (the keys of
    ``TrackingEnv``'s info, each with Gymnasium's ``_key`` mask, all true), see
    :meth:`uavtrack._core.VecWorld.step` for the array types.

    Autoreset is Gymnasium's ``NEXT_STEP`` mode (``metadata["autoreset_mode"]``): the step
    that ends world ``i``'s episode returns its last observation with ``terminated`` or
    ``truncated`` set; the next :meth:`step` ignores world ``i``'s action, starts a new
    episode there and returns its first observation with reward 0 and both flags false.
    New episodes are drawn from :attr:`np_random` (seeded by ``reset(seed=...)``) in world
    order, so the same seed and actions give the same episodes for any thread count.

    ``reset(options={"specs": [...]})`` starts the given N episodes; without them ``reset``
    starts `specs` when they were given here, else N episodes drawn like
    :class:`TrackingEnv`'s (from `towns`, `target_types`, `distances`).

    Args:
        specs: The episodes every ``reset`` starts (one spec per world, dicts or JSON); without
            them `num_envs` episodes are drawn.
        num_envs: The number of worlds; needed without `specs`, else ``len(specs)``.
        towns: Towns to draw episodes in (at reset without specs and at every autoreset).
        target_types: Target types to draw from.
        distances: Distance categories to draw from.
        threads: Rayon worker threads; 0 uses all cores. Results do not depend on it.
        ticks_per_step: Control ticks per observation (5 at 25 Hz).
        images: Render every world's camera (the ``images`` key, ``(N, 4, 224, 224, 3)``);
            off, the env steps about 10x faster. The same flag as :class:`TrackingEnv`'s.
        **spec_options: Passed to :func:`uavtrack.sample_spec` (horizon, tolerance, ...).

    Raises:
        InvalidParameterError: an argument out of range or of the wrong type.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        specs: Sequence[Spec | str] | None = None,
        *,
        num_envs: int | None = None,
        towns: Sequence[str] = ("Town05",),
        target_types: Sequence[str] = TARGET_TYPES,
        distances: Sequence[str] = DISTANCES,
        threads: int = 0,
        ticks_per_step: int = TICKS_PER_STEP,
        images: bool = True,
        **spec_options: Any,
    ) -> None:
        super().__init__()
        self._specs = None if specs is None else _spec_texts("specs", specs)
        if num_envs is None:
            if self._specs is None:
                raise InvalidParameterError("VecEnv needs specs or num_envs; got neither")
            num_envs = len(self._specs)
        self.num_envs = check_int("num_envs", num_envs, 1, NUM_ENVS_MAX)
        if self._specs is not None and self.num_envs != len(self._specs):
            raise InvalidParameterError(
                f"invalid num_envs {num_envs}; expected len(specs) = {len(self._specs)}"
            )
        self.threads = check_int("threads", threads, 0, THREADS_MAX)
        self.ticks_per_step = check_int("ticks_per_step", ticks_per_step, 1, CHUNK_LEN)
        self.images_on = check_bool("images", images)
        self.towns = check_names("towns", towns, ALL_TOWNS)
        self.target_types = check_names("target_types", target_types, TARGET_TYPES)
        self.distances = check_names("distances", distances, DISTANCES)
        # One draw now, so that bad spec options fail here rather than at some autoreset; a
        # phrase that this one episode happens not to offer is no error of the options.
        try:
            sample_spec(self.towns[0], 0, self.target_types[0], self.distances[0], **spec_options)
        except SamplingError:
            pass
        self.spec_options = spec_options
        self.single_action_space = action_space()
        self.single_observation_space = observation_space(self.images_on)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self._world: _core.VecWorld | None = None
        # Worlds whose episode ended at the last step: the next step starts a new one there.
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._instructions = np.full(self.num_envs, "", dtype=object)

    @property
    def world(self) -> _core.VecWorld:
        """The running worlds; raises if `reset` was not called."""
        if self._world is None:
            raise EpisodeNotRunningError("call reset() before using the environment")
        return self._world

    def _draw(self) -> str:
        spec = _sample(
            self.np_random, self.towns, self.target_types, self.distances, self.spec_options
        )
        return json.dumps(spec)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Starts an episode in every world; returns the first observations and infos.

        Raises:
            InvalidParameterError: ``options["specs"]`` is not a list of `num_envs` specs.
        """
        super().reset(seed=seed)
        given = (options or {}).get("specs")
        if given is not None:
            texts = _spec_texts('options["specs"]', given)
            if len(texts) != self.num_envs:
                raise InvalidParameterError(
                    f'invalid options["specs"] ({len(texts)} specs); expected {self.num_envs}'
                )
        elif self._specs is not None:
            texts = self._specs
        else:
            texts = [self._draw() for _ in range(self.num_envs)]
        self._world = _core.VecWorld(texts, self.threads, self.ticks_per_step, self.images_on)
        self._autoreset[:] = False
        self._read_instructions()
        out = self._world.observation()
        return self._obs(out), self._infos(out)

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Steps every world with its chunk, float ``(N, 25, 4)``.

        Returns:
            ``(obs, rewards, terminations, truncations, infos)``, each stacked over the worlds;
            rewards are float64 (1.0 for a tracked step), the flags bool.

        Raises:
            InvalidActionError: wrong shape or dtype (NaN or Inf are an invalid control).
            EpisodeNotRunningError: `reset` was not called.
        """
        world = self.world
        chunks = as_actions(actions, (self.num_envs,))
        # The worlds due for an autoreset are finished, so the core holds them and their
        # actions are ignored; their rows are then replaced by their new episodes' starts.
        out = world.step(chunks)
        restarted = np.flatnonzero(self._autoreset)
        for i in restarted:
            first = world.reset(int(i), self._draw())
            for key, column in out.items():
                column[i] = first[key][0]
        if restarted.size:
            self._read_instructions()
        terminations, truncations = _outcome(out["termination"])
        rewards = out["tracked"].astype(np.float64)
        rewards[restarted] = 0.0
        terminations[restarted] = False
        truncations[restarted] = False
        self._autoreset = terminations | truncations
        return self._obs(out), rewards, terminations, truncations, self._infos(out)

    def _read_instructions(self) -> None:
        specs = self.world.spec_jsons()
        self._instructions = np.array([json.loads(s)["instruction"] for s in specs], dtype=object)

    def _obs(self, out: dict[str, Any]) -> dict[str, np.ndarray]:
        obs = {"state": out["state"], "target_pose": out["target_pose"]}
        if self.images_on:
            images = self.world.images()
            assert images is not None, "the worlds render when images are on"
            obs["images"] = images
        return obs

    def _infos(self, out: dict[str, Any]) -> dict[str, Any]:
        infos = dict(out)
        infos["instruction"] = self._instructions.copy()
        # Gymnasium's vector infos pair every key with a mask of the worlds that report it:
        # every world reports every field.
        for key in list(infos):
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return infos

    def images(self, indices: Sequence[int] | None = None) -> np.ndarray | None:
        """The frame histories of the worlds at `indices` (default all).

        Returns:
            uint8 ``(K, 4, 224, 224, 3)``, or None without images.
        """
        return self.world.images(None if indices is None else list(indices))

    def observation(self) -> dict[str, Any]:
        """The latest step outputs of all worlds, stacked (the keys of ``infos``, no masks)."""
        return self.world.observation()

    def expert_actions(self, mode: str = "expert", plan: bool = False) -> np.ndarray:
        """The expert's chunks for all worlds, ``(N, 25, 4)``.

        With `plan`, its continuous plans instead (what the collections store as
        ``action.plan`` and the models learn from), the label of an on-line round.
        """
        return self.world.expert_actions(mode, plan)

    def reset_at(self, index: int, spec: Spec | str) -> dict[str, Any]:
        """Starts episode `spec` in world `index` now; returns its first output (a batch of 1).

        Raises:
            InvalidParameterError: `index` is not a world index.
        """
        index = check_int("index", index, 0, self.num_envs - 1)
        out = self.world.reset(index, spec_to_json(spec))
        self._autoreset[index] = False
        self._read_instructions()
        return out

    def results(self) -> list[dict[str, Any]]:
        """Each world's episode result (of the episode it runs or has just ended)."""
        return [json.loads(r) for r in self.world.results_json()]

    @property
    def spec_dicts(self) -> list[Spec]:
        """Each world's current episode spec."""
        return [json.loads(s) for s in self.world.spec_jsons()]

    @property
    def done(self) -> np.ndarray:
        """Which worlds have finished their episode (and start a new one at the next step)."""
        return self.world.observation()["done"]

    def close_extras(self, **kwargs: Any) -> None:
        """Drops the worlds."""
        self._world = None


ENV_ID = "uavtrack/Tracking-v0"


def register_envs() -> None:
    """Registers :data:`ENV_ID` with Gymnasium, once.

    ``gymnasium.make`` builds a :class:`TrackingEnv`, ``gymnasium.make_vec`` a :class:`VecEnv`
    (its vector entry point). Importing :mod:`uavtrack` calls this; a second call (a
    re-import) leaves the registry as it is rather than re-registering, which Gymnasium would
    warn about.
    """
    if ENV_ID not in gym.registry:
        gym.register(
            ENV_ID,
            entry_point="uavtrack.benchmark.env:TrackingEnv",
            vector_entry_point="uavtrack.benchmark.env:VecEnv",
        )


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
