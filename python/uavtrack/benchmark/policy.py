"""What the harness evaluates: the :class:`Policy` protocol, its batch, and the built-ins.

A policy is any object with a ``name``, the :class:`PolicyInputs` it wants and
``run(batch) -> (actions, target_pose)``: an exported ONNX model
(:class:`uavtrack.OnnxPolicy`), a built-in baseline (:class:`BuiltinPolicy`), or a Python
object such as a torch model in a small wrapper, evaluated without exporting it first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..errors import InvalidParameterError, PolicyRuntimeError
from .protocol import ACTION_DIM, CHUNK_LEN
from .scoring import BUILTIN_POLICIES

CHUNK_SHAPE = (CHUNK_LEN, ACTION_DIM)
# Trained models shipped inside the package (uavtrack/policies/), by the name that evaluates
# them: the reference UAV-Track VLA (docs/MODEL.md), trained with `make reference-model`.
BUNDLED_POLICIES: dict[str, str] = {"vla": "uavtrack-vla.onnx"}


def bundled_policy_path(name: str) -> Path:
    """The file of the bundled policy `name` (:data:`BUNDLED_POLICIES`).

    Raises:
        PolicyLoadError: `name` is not bundled, or its file is missing from this installation.
    """
    from ..errors import PolicyLoadError

    if name not in BUNDLED_POLICIES:
        raise PolicyLoadError(
            f"unknown bundled policy {name!r}; expected one of {', '.join(BUNDLED_POLICIES)}"
        )
    path = Path(__file__).parents[1] / "policies" / BUNDLED_POLICIES[name]  # uavtrack/policies/
    if not path.is_file():
        raise PolicyLoadError(
            f"the bundled policy {name!r} is missing from this installation ({path}); "
            "reinstall uavtrack, or train and export one with `make reference-model`"
        )
    return path


@dataclass(frozen=True)
class PolicyInputs:
    """Which optional inputs a policy wants in its :class:`PolicyBatch`.

    State, instructions, episode keys and step indices always come; these cost something.

    Attributes:
        images: The 4-frame camera history (the worlds render only when some policy asks).
        noise: Seeded standard-normal noise ``[B, 25, 4]`` (a flow-matching policy's input),
            drawn from each episode's own stream so that results do not depend on the batch.
        privileged: Access to the world's expert (``batch.expert``) and the target's true
            pose (``batch.target_pose``); for baselines only.
    """

    images: bool = True
    noise: bool = False
    privileged: bool = False


@dataclass(frozen=True)
class PolicyBatch:
    """One policy call's inputs: row ``i`` is one running episode.

    Attributes:
        state: S_t, float32 ``[B, 4]``.
        instructions: The instruction of each row, as text.
        keys: Each row's episode key (``suite/town/cell/index``); a stateful policy can tell
            episodes apart by it.
        steps: Each row's control step, int64 ``[B]``; 0 is the first step of an episode.
        images: Frames t-3 .. t, uint8 ``[B, 4, 224, 224, 3]``, black before t = 3; None unless
            ``inputs.images``.
        noise: float32 ``[B, 25, 4]``; None unless ``inputs.noise``.
        expert: ``expert(mode)`` gives the privileged expert's chunks ``[B, 25, 4]`` for
            ``"expert"``, ``"perturbed"`` or ``"wander"``; None unless ``inputs.privileged``.
        target_pose: The target's true pose P_t in the body frame, float32 ``[B, 4]``; None
            unless ``inputs.privileged``.
    """

    state: np.ndarray
    instructions: tuple[str, ...]
    keys: tuple[str, ...]
    steps: np.ndarray
    images: np.ndarray | None = None
    noise: np.ndarray | None = None
    expert: Callable[[str], np.ndarray] | None = None
    target_pose: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.keys)


@runtime_checkable
class Policy(Protocol):
    """What :func:`uavtrack.evaluate` runs.

    Optional attributes, read when present: ``source`` (a string naming where the policy
    comes from; a resumed run must have the same) and ``metadata`` (a dict recorded in
    ``run.json``; a ``sha256`` there must also match on resume).

    Attributes:
        name: Shown in the tables and the default run name.
        inputs: The optional inputs it wants.
    """

    name: str
    inputs: PolicyInputs

    def run(self, batch: PolicyBatch) -> tuple[Any, Any]:
        """Actions for every row: float ``[B, 25, 4]``, and ``[B, 4]`` target poses or None.

        Anything ``numpy.asarray`` reads is accepted (CPU torch tensors without grad too).
        """
        ...


class BuiltinPolicy:
    """A built-in policy that reads the world directly (privileged): expert, perturbed, hover.

    Args:
        name: One of :data:`uavtrack.BUILTIN_POLICIES`.
    """

    inputs = PolicyInputs(images=False, privileged=True)

    def __init__(self, name: str) -> None:
        if name not in BUILTIN_POLICIES:
            raise InvalidParameterError(
                f"unknown built-in policy {name!r}; expected one of {', '.join(BUILTIN_POLICIES)}"
            )
        self.name = name
        self.source = f"builtin:{name}"

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, None]:
        """The expert's chunks, or zeros for hover."""
        if self.name == "hover":
            return np.zeros((len(batch), *CHUNK_SHAPE), dtype=np.float32), None
        if batch.expert is None:
            raise InvalidParameterError(
                f"built-in {self.name!r} reads the world's expert; this batch has no expert "
                "(the harness gives one to policies whose inputs are privileged)"
            )
        return batch.expert(self.name), None


def policy_info(policy: Policy) -> dict[str, Any]:
    """What ``run.json`` records of a policy: name, source and its metadata."""
    cls = type(policy)
    source = getattr(policy, "source", None) or f"python:{cls.__module__}.{cls.__qualname__}"
    info: dict[str, Any] = {"name": str(policy.name), "source": str(source)}
    metadata = getattr(policy, "metadata", None)
    if isinstance(metadata, dict):
        info |= metadata
    return info


def run_policy(policy: Policy, batch: PolicyBatch) -> tuple[np.ndarray, np.ndarray | None]:
    """Calls ``policy.run`` and checks what it returned.

    Returns:
        ``actions`` float32 ``[B, 25, 4]`` and ``target_pose`` float32 ``[B, 4]`` or None.

    Raises:
        PolicyRuntimeError: the output is not a pair of arrays of those shapes.
    """
    out = policy.run(batch)
    b = len(batch)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise PolicyRuntimeError(
            f"policy {policy.name!r} returned {type(out).__name__}; expected a tuple "
            "(actions, target_pose or None)"
        )
    actions = _as_float32(policy, "actions", out[0], (b, *CHUNK_SHAPE))
    pose = None if out[1] is None else _as_float32(policy, "target_pose", out[1], (b, 4))
    return actions, pose


def _as_float32(policy: Policy, what: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except Exception as e:  # a CUDA tensor, a tensor that requires grad, a ragged list
        raise PolicyRuntimeError(
            f"policy {policy.name!r} returned {what} that numpy cannot read ({e}); return "
            "numpy arrays (for torch: tensor.detach().cpu().numpy())"
        ) from e
    if arr.dtype.kind not in "fiu" or arr.shape != shape:
        raise PolicyRuntimeError(
            f"policy {policy.name!r} returned {what} {arr.dtype} {list(arr.shape)}; "
            f"expected float32 {list(shape)}"
        )
    return np.ascontiguousarray(arr, dtype=np.float32)


def load_policy(
    policy: str | Path | Policy, device: str | list[str] = "cpu", threads: int = 0
) -> Policy:
    """A policy from a built-in or bundled name, an ``.onnx`` path, or a :class:`Policy` object.

    Built-in names are :data:`uavtrack.BUILTIN_POLICIES` and the servo baselines
    (``servo``, ``servo:noise=SIGMA``, ``servo:pose=MODEL``; :mod:`uavtrack.benchmark.servo`).

    Raises:
        InvalidParameterError: `policy` is neither a name, a path nor a :class:`Policy`.
    """
    from .onnx_policy import OnnxPolicy
    from .servo import SERVO_USAGE, is_servo_name, load_servo

    if isinstance(policy, str) and policy in BUILTIN_POLICIES:
        return BuiltinPolicy(policy)
    if isinstance(policy, str) and is_servo_name(policy):
        return load_servo(policy, device=device, threads=threads)
    if isinstance(policy, str) and policy in BUNDLED_POLICIES:
        return OnnxPolicy(bundled_policy_path(policy), device=device, threads=threads)
    if isinstance(policy, str | Path):
        return OnnxPolicy(policy, device=device, threads=threads)
    candidate: object = policy  # typed as a Policy, but a user may pass anything
    if isinstance(candidate, Policy) and isinstance(candidate.inputs, PolicyInputs):
        return candidate
    missing = [m for m in ("name", "inputs", "run") if not hasattr(candidate, m)]
    why = f"it lacks {', '.join(missing)}" if missing else "its inputs is not a PolicyInputs"
    raise InvalidParameterError(
        f"invalid policy {type(candidate).__name__}: {why}; expected a built-in or bundled "
        f"name ({', '.join((*BUILTIN_POLICIES, SERVO_USAGE, *BUNDLED_POLICIES))}), an .onnx "
        "path, or an object with name, inputs (uavtrack.PolicyInputs) and run(batch) (the "
        "uavtrack.Policy protocol)"
    )
