"""uavtrack: a fast, reproducible closed-loop benchmark for language-guided embodied UAV tracking.

The Rust core (``uavtrack._core``) simulates the city, the UAV and the scoring; this package
drives it: episode specs, Gymnasium environments, built-in policies and the CLI.
"""

from __future__ import annotations

from . import errors
from ._core import Town, camera_model, project_points, relative_pose
from ._core import __version__ as __version__
from .env import TrackingEnv, VecEnv, check_env
from .scoring import BUILTIN_POLICIES, run_builtin, summarize
from .specs import (
    ALL_TOWNS,
    DISTANCES,
    SEEN_TOWNS,
    TARGET_TYPES,
    UNSEEN_TOWNS,
    episode_grid,
    resolve_towns,
    sample_spec,
    spec_to_json,
)

Env = TrackingEnv

__all__ = [
    "ALL_TOWNS",
    "BUILTIN_POLICIES",
    "DISTANCES",
    "Env",
    "SEEN_TOWNS",
    "TARGET_TYPES",
    "Town",
    "TrackingEnv",
    "UNSEEN_TOWNS",
    "VecEnv",
    "camera_model",
    "check_env",
    "episode_grid",
    "errors",
    "project_points",
    "relative_pose",
    "resolve_towns",
    "run_builtin",
    "sample_spec",
    "spec_to_json",
    "summarize",
]
