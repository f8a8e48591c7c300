"""The ``servo`` baselines: a pursuit controller on an estimate of the target's pose.

The controller (``uavtrack_core::servo``) reads one estimate of P_t per step and flies toward a
stand-off point behind and above the target, facing it; it has no map and no obstacle
avoidance. Where the estimate comes from makes three policies:

- ``servo``: the target's true pose. Privileged, like the expert: what perfect perception
  gives a simple controller.
- ``servo:noise=SIGMA``: the true pose with Gaussian noise each step (SIGMA metres on x and y,
  0.3 SIGMA on z, 0.1 SIGMA radians on the yaw), drawn from each episode's own noise stream, so
  that SR against SIGMA is a perception-accuracy curve.
- ``servo:pose=MODEL``: the ``target_pose`` output of a learned model (an ``.onnx`` path or a
  bundled name): a modular policy, the model perceives and the controller acts. Not
  privileged: it reads nothing of the world but what the model returns.

``coast=K`` (with any of them) carries the last estimate through up to K steps without one
(a NaN row: the model says "not in view"), moved by the UAV's own motion S_t
(``uavtrack_core::servo::coast``), instead of hovering.

All three take the target type and the distance window from the instruction, by the
benchmark's 176 prompts (what a reader of the instruction knows).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from .. import _core
from ..errors import InvalidParameterError, PolicyRuntimeError
from .policy import Policy, PolicyBatch, PolicyInputs, policy_info, run_policy
from .prompts import all_prompts

SERVO = "servo"
# How a servo is named, for messages that list the policies.
SERVO_USAGE = "servo[:noise=SIGMA,pose=MODEL,coast=K]"
# Scale of each axis of the pose noise, per metre of SIGMA: x, y, z (m) and yaw (rad).
NOISE_AXES = np.array(_core.SERVO_NOISE_AXES, dtype=np.float32)
NOISE_MAX_M = 100.0
OPTIONS = ("noise", "pose", "coast")
COAST_MAX = 1000


def is_servo_name(name: str) -> bool:
    """Whether `name` names a servo baseline (``servo`` or ``servo:OPTIONS``)."""
    return name == SERVO or name.startswith(SERVO + ":")


def parse_servo_name(name: str) -> dict[str, str]:
    """The options of ``servo[:key=value[,key=value]]``, e.g. ``servo:noise=1.0``.

    Raises:
        InvalidParameterError: an unknown option, one without a value, or one given twice.
    """
    if not is_servo_name(name):
        raise InvalidParameterError(f"invalid servo policy {name!r}; expected 'servo[:OPTIONS]'")
    options: dict[str, str] = {}
    body = name[len(SERVO) + 1 :]
    for part in (p for p in body.split(",") if p) if body else ():
        key, sep, value = part.partition("=")
        if key not in OPTIONS or not sep or not value or key in options:
            raise InvalidParameterError(
                f"invalid servo option {part!r} in {name!r}; expected each of "
                f"{', '.join(o + '=...' for o in OPTIONS)} at most once, e.g. 'servo:noise=1.0' "
                "or 'servo:pose=vla'"
            )
        options[key] = value
    return options


@cache
def _cells() -> dict[str, tuple[str, str]]:
    return {p.text: (p.target_type, p.distance) for p in all_prompts()}


def instruction_cell(instruction: str) -> tuple[str, str]:
    """The (target type, distance category) that one of the benchmark's prompts asks for.

    Raises:
        InvalidParameterError: `instruction` is none of the 176 prompts.
    """
    cell = _cells().get(instruction)
    if cell is None:
        raise InvalidParameterError(
            f"the servo reads the target type and distance from the benchmark's 176 prompts "
            f"(`uavtrack prompts`); got the instruction {instruction!r}"
        )
    return cell


class ServoPolicy:
    """The pursuit controller on the true, a noisy or a learned pose estimate (module doc).

    Args:
        noise: Per-step pose noise SIGMA in metres (0: the true pose); privileged.
        pose: A policy whose ``target_pose`` output is the estimate (a modular policy); None
            flies on the true pose.
        coast: Steps the last estimate is carried through without a new one (0: hover).

    Raises:
        InvalidParameterError: `noise` is not a finite number in [0, 100], or given with
            `pose`; `coast` is not an integer in [0, 1000].
    """

    def __init__(self, noise: float = 0.0, pose: Policy | None = None, coast: int = 0) -> None:
        if not (isinstance(coast, int) and 0 <= coast <= COAST_MAX):
            raise InvalidParameterError(
                f"invalid servo coast {coast!r}; expected a number of steps in [0, {COAST_MAX}]"
            )
        self.coast = coast
        self._misses: dict[str, int] = {}
        if not (isinstance(noise, int | float) and 0.0 <= float(noise) <= NOISE_MAX_M):
            raise InvalidParameterError(
                f"invalid servo noise {noise!r}; expected a number of metres in "
                f"[0, {NOISE_MAX_M:g}]"
            )
        if pose is not None and noise:
            raise InvalidParameterError(
                "servo takes noise= or pose=, not both: the noise is added to the true pose"
            )
        self.noise = float(noise)
        self.pose = pose
        self._previous: dict[str, np.ndarray] = {}
        # The source spells the policy's name back: builtin:servo[:noise=..,pose=..,coast=..].
        options = [f"noise={self.noise:g}"] if self.noise else []
        if pose is None:
            self.name = f"{SERVO}-noise{self.noise:g}" if self.noise else SERVO
            self.inputs = PolicyInputs(images=False, noise=self.noise > 0, privileged=True)
            self.metadata: dict[str, Any] = {"servo": {"pose": "true", "noise_m": self.noise}}
        else:
            inner = policy_info(pose)
            self.name = f"{SERVO}-{inner['name']}"
            options.append(f"pose={inner['source']}")
            self.inputs = pose.inputs
            self.metadata = {"servo": {"pose": inner}}
            if "sha256" in inner:  # a resumed run checks it is the same model
                self.metadata["sha256"] = inner["sha256"]
        if coast:
            self.name += f"-coast{coast}"
            options.append(f"coast={coast}")
        self.source = f"builtin:{SERVO}" + (":" + ",".join(options) if options else "")
        self.metadata["servo"]["coast_steps"] = coast

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, np.ndarray]:
        """The controller's chunks, and the pose estimate it flew on as ``target_pose``."""
        estimates = np.array(self._estimates(batch), dtype=np.float32)  # a copy we may edit
        previous = np.full_like(estimates, np.nan)
        coasting = []
        for i, (key, step) in enumerate(zip(batch.keys, batch.steps, strict=True)):
            before = self._previous.get(key) if step > 0 else None
            misses = self._misses.get(key, 0) if step > 0 else 0
            missed = not np.isfinite(estimates[i]).all()
            self._misses[key] = misses + 1 if missed else 0
            if before is None or not np.isfinite(before).all():
                continue
            if not missed:
                if not misses:  # no feed-forward across a gap: the target moved unseen
                    previous[i] = before
            elif misses < self.coast:
                coasting.append(i)
        if coasting:  # carried by the UAV's motion; no feed-forward from a carried estimate
            rows = np.asarray(coasting)
            before = np.stack([self._previous[batch.keys[i]] for i in coasting])
            state = np.ascontiguousarray(batch.state[rows], dtype=np.float32)
            estimates[rows] = _core.servo_coast(before, state)
        cells = [instruction_cell(text) for text in batch.instructions]
        chunks = _core.servo_chunks(
            estimates, previous, [c[0] for c in cells], [c[1] for c in cells]
        )
        for key, estimate in zip(batch.keys, estimates, strict=True):
            self._previous[key] = estimate
        return chunks, estimates

    def _estimates(self, batch: PolicyBatch) -> np.ndarray:
        if self.pose is not None:
            _, pose = run_policy(self.pose, batch)
            if pose is None:
                raise PolicyRuntimeError(
                    f"policy {self.pose.name!r} returned no target_pose; servo:pose= needs a "
                    "model with the grounding head (a target_pose output)"
                )
            return pose
        if batch.target_pose is None:
            raise InvalidParameterError(
                "the servo reads the target's true pose; this batch has none (the harness "
                "gives it to policies whose inputs are privileged)"
            )
        truth = np.asarray(batch.target_pose, dtype=np.float32)
        if not self.noise:
            return truth
        if batch.noise is None:
            raise InvalidParameterError("servo:noise= needs the batch's seeded noise")
        # The first row of each episode's seeded draw: the same noise whatever the batch.
        return truth + self.noise * NOISE_AXES * batch.noise[:, 0, :]


def load_servo(name: str, device: str | list[str] = "cpu", threads: int = 0) -> ServoPolicy:
    """The servo baseline `name` names (``servo``, ``servo:noise=1``, ``servo:pose=vla``).

    Raises:
        InvalidParameterError: a malformed name or option value.
        PolicyLoadError: the pose model cannot be loaded.
    """
    from .policy import load_policy

    options = parse_servo_name(name)
    pose = None
    if "pose" in options:
        if is_servo_name(options["pose"]):
            raise InvalidParameterError(f"servo:pose= needs a learned model; got {name!r}")
        pose = load_policy(options["pose"], device=device, threads=threads)
    coast = 0
    if "coast" in options:
        text = options["coast"]
        coast = int(text) if text.isdigit() and len(text) <= 4 else -1
        if not 0 <= coast <= COAST_MAX:
            raise InvalidParameterError(
                f"invalid servo coast {text!r} in {name!r}; expected a number of steps in "
                f"[0, {COAST_MAX}]"
            )
    noise = 0.0
    if "noise" in options:
        try:
            noise = float(options["noise"])
        except ValueError:
            noise = float("nan")
        if not np.isfinite(noise):
            raise InvalidParameterError(
                f"invalid servo noise {options['noise']!r} in {name!r}; expected a number of "
                f"metres in [0, {NOISE_MAX_M:g}]"
            )
    return ServoPolicy(noise=noise, pose=pose, coast=coast)
