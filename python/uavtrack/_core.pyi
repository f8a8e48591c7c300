"""Type stubs of the Rust extension ``uavtrack._core`` (written by hand).

``make lint`` checks them against the built extension with ``python -m mypy.stubtest``: every
exported name, and each function's parameters and defaults (pyo3's text signatures). pyo3
classes take their arguments in ``__new__`` and cannot be subclassed (``@final``).
"""

from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "ALL_TOWNS",
    "SEEN_TOWNS",
    "UNSEEN_TOWNS",
    "SERVO_NOISE_AXES",
    "Town",
    "World",
    "VecWorld",
    "sample_spec",
    "validate_spec",
    "seen_instructions",
    "run_builtin",
    "Summarizer",
    "summarize",
    "paired_difference_interval",
    "project_points",
    "camera_model",
    "relative_pose",
    "benchmark_render",
    "protocol_preset",
    "validate_protocol",
    "protocol_constants",
    "servo_chunks",
    "servo_coast",
    "build_suite",
    "standard_cells",
    "collection_specs",
    "record_expert_episodes",
]

__version__: str
ALL_TOWNS: list[str]
SEEN_TOWNS: list[str]
UNSEEN_TOWNS: list[str]
SERVO_NOISE_AXES: list[float]

# Private aliases: stubtest would look for public ones in the extension.
_F32 = npt.NDArray[np.float32]
_U8 = npt.NDArray[np.uint8]

@final
class Town:
    """A town's static geometry (built once per process and road source, shared)."""

    def __new__(cls, name: str, roads: str | None = None) -> Town: ...
    @property
    def name(self) -> str: ...
    @property
    def roads_source(self) -> str: ...
    @property
    def seen(self) -> bool: ...
    @property
    def bounds(self) -> tuple[float, float, float, float]: ...
    def nodes(self) -> _F32: ...
    def lanes(self) -> tuple[list[_F32], _F32]: ...
    def roads(self) -> _F32: ...
    def buildings(self) -> _F32: ...
    def obstacles(self) -> _F32: ...
    def crossings(self) -> _F32: ...
    def collider_count(self) -> int: ...

@final
class World:
    """One episode's world."""

    def __new__(
        cls,
        spec_json: str,
        ticks_per_step: int = 5,
        images: bool = False,
        antialias: bool = False,
    ) -> World: ...
    def step(self, actions: _F32) -> dict[str, Any]:
        """Executes a [25, 4] chunk and returns the step's dict.

        Keys: ``step``, ``state``, ``target_pose``, ``tracked``, ``valid_control``, ``in_fov``,
        ``visible_fraction``, ``fov_fraction``, ``distance``, ``in_range``,
        ``consecutive_misses``, ``termination``, ``done``, ``collision`` (None or the kind),
        ``uav_pose``, ``target_world_pose``, ``bbox``, ``bbox_policy``,
        ``pixel_visible_fraction`` (None without images). ``bbox`` is the target's projected
        box in native pixels, ``bbox_policy`` the same in policy-frame pixels, each an
        ``(x0, y0, x1, y1)`` tuple or None where it does not project. Poses and ``state`` are
        float32 [4] arrays.
        """
    def expert_action(self, mode: str = "expert") -> _F32: ...
    def images(self) -> _U8 | None: ...
    def render(self, native: bool = False, antialias: bool = False) -> _U8: ...
    def render_buffers(self, native: bool = False, antialias: bool = False) -> dict[str, Any]: ...
    def render_topdown(self, size: int = 1024) -> _U8: ...
    def observation(self) -> dict[str, Any]: ...
    def result_json(self) -> str: ...
    @property
    def spec_json(self) -> str: ...
    @property
    def done(self) -> bool: ...
    @property
    def steps(self) -> int: ...
    @property
    def target_index(self) -> int: ...
    def actor_attributes_json(self) -> str: ...
    def actor_state(self) -> dict[str, _F32]: ...

@final
class VecWorld:
    """N worlds stepped together on a rayon pool."""

    def __new__(
        cls,
        spec_jsons: list[str],
        threads: int = 0,
        ticks_per_step: int = 5,
        images: bool = False,
    ) -> VecWorld: ...
    def __len__(self) -> int: ...
    def images(self, indices: list[int] | None = None) -> npt.NDArray[np.uint8] | None: ...
    def step(self, actions: _F32) -> dict[str, Any]:
        """Steps every running world with its chunk ([N, 25, 4]); finished worlds hold.

        The dict has the keys of :meth:`World.step`, each value the N worlds' values stacked
        along a leading axis: bool, uint32 and float32 [N] arrays, float32 [N, 4] for poses,
        ``state`` and the boxes (a row of NaN where a world has no box),
        ``pixel_visible_fraction`` float32 [N] (NaN without images), and object arrays of str
        for ``termination`` and of str or None for ``collision``.
        """
    def expert_actions(self, mode: str = "expert", plan: bool = False) -> _F32: ...
    def reset(self, index: int, spec_json: str) -> dict[str, Any]:
        """Starts a new episode in world `index`; its first output as a batch of one."""
    def observation(self) -> dict[str, Any]:
        """The latest outputs of all worlds, as :meth:`step` returns them."""
    def result_json(self, index: int) -> str: ...
    def results_json(self) -> list[str]: ...
    def spec_jsons(self) -> list[str]: ...

def sample_spec(
    town: str,
    seed: int,
    target_type: str,
    distance: str,
    *,
    protocol: str | None = None,
    phrase: str | None = None,
) -> str: ...
def protocol_preset(name: str) -> str: ...
def validate_protocol(protocol_json: str) -> tuple[str, str]: ...
def protocol_constants() -> dict[str, Any]: ...
def standard_cells() -> str: ...
def build_suite(
    suite: str,
    towns: list[str],
    cells_json: str,
    episodes_per_cell: int,
    seed: int,
    protocol_json: str,
    keep_towns: list[str] | None = None,
    keep_cells: list[int] | None = None,
    threads: int = 0,
) -> str: ...
def collection_specs(
    towns: list[str],
    seed: int,
    start: int,
    count: int,
    protocol_json: str,
    threads: int = 0,
) -> str:
    """Collection episodes ``start .. start + count`` as JSON ({key, town, cell, index, spec})."""

def record_expert_episodes(
    spec_jsons: list[str],
    modes: list[str],
    threads: int = 0,
    ticks_per_step: int = 5,
    native: bool = False,
) -> list[dict[str, Any]]:
    """Expert episodes recorded step by step: frames, state, action, plan, poses, tracked.

    With `native`, also ``native_frames`` uint8 [T, 600, 800, 3].
    """

def validate_spec(spec_json: str) -> str: ...
def seen_instructions() -> str: ...

@final
class Summarizer:
    """Episode results added one at a time, with the running SR and ATF."""

    def __new__(cls) -> Summarizer: ...
    def add(self, episode: dict[str, Any]) -> None: ...
    def extend(self, episodes: list[dict[str, Any]]) -> None: ...
    def __len__(self) -> int: ...
    @property
    def sr(self) -> float: ...
    @property
    def atf(self) -> float: ...
    def summary(self) -> dict[str, Any]: ...

def summarize(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary of episode results (see ``uavtrack.summarize``)."""

def paired_difference_interval(baseline: list[int], other: list[int]) -> tuple[float, float]:
    """The 95% bootstrap interval of the mean of ``other[i] - baseline[i]``."""

def run_builtin(
    spec_jsons: list[str], policy: str, threads: int = 0, ticks_per_step: int = 5
) -> list[dict[str, Any]]: ...
def servo_chunks(
    estimates: _F32, previous: _F32, target_types: list[str], distances: list[str]
) -> _F32:
    """The servo baseline's chunks ``[B, 25, 4]`` from pose estimates ``[B, 4]`` (NaN: hover)."""

def servo_coast(previous: _F32, states: _F32) -> _F32:
    """Estimates ``[B, 4]`` carried one step by the UAV's own motion ``S_t`` ``[B, 4]``."""

def project_points(uav_pose: list[float] | tuple[float, ...], points: _F32) -> dict[str, Any]: ...
def camera_model() -> dict[str, Any]: ...
def relative_pose(
    uav: list[float] | tuple[float, ...], target: list[float] | tuple[float, ...]
) -> list[float]: ...
def benchmark_render(
    spec_json: str, frames: int, native: bool = False, threads: int = 0
) -> float: ...
