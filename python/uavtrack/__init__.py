"""uavtrack: a fast, reproducible closed-loop benchmark for language-guided embodied UAV tracking.

The Rust core (``uavtrack._core``) simulates the city, the UAV and the scoring; this package
drives it: episode specs, Gymnasium environments, the evaluation harness for any policy
(ONNX, built-in or a Python object), result tables and the CLI.
"""

from __future__ import annotations

from . import errors
from ._core import Town, camera_model, project_points, relative_pose
from ._core import __version__ as __version__
from .benchmark.env import ENV_ID, TrackingEnv, VecEnv, check_env, register_envs
from .benchmark.harness import evaluate
from .benchmark.onnx_policy import OnnxPolicy
from .benchmark.policy import BuiltinPolicy, Policy, PolicyBatch, PolicyInputs, load_policy
from .benchmark.prompts import Prompt, all_prompts, seen_prompts, zero_shot_prompts
from .benchmark.results import EvaluationResults
from .benchmark.scoring import BUILTIN_POLICIES, run_builtin, summarize
from .benchmark.specs import (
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
from .benchmark.suites import SUITES, Episode, build_suite

Env = TrackingEnv

# gymnasium.make / make_vec("uavtrack/Tracking-v0"); a re-import leaves the registry as it is.
register_envs()

__all__ = [
    "ALL_TOWNS",
    "BUILTIN_POLICIES",
    "DISTANCES",
    "ENV_ID",
    "BuiltinPolicy",
    "Env",
    "Episode",
    "EvaluationResults",
    "OnnxPolicy",
    "Policy",
    "PolicyBatch",
    "PolicyInputs",
    "Prompt",
    "SEEN_TOWNS",
    "SUITES",
    "TARGET_TYPES",
    "Town",
    "TrackingEnv",
    "UNSEEN_TOWNS",
    "VecEnv",
    "all_prompts",
    "build_suite",
    "camera_model",
    "check_env",
    "episode_grid",
    "errors",
    "evaluate",
    "load_policy",
    "project_points",
    "relative_pose",
    "resolve_towns",
    "run_builtin",
    "sample_spec",
    "seen_prompts",
    "spec_to_json",
    "summarize",
    "zero_shot_prompts",
]
