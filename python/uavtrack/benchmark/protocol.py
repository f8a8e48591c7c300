"""The benchmark's protocol: the paper's constants and the readings that change scores.

The constants are defined once, in the Rust core (``crates/uavtrack_core/src/protocol.rs``,
each citing the paper), and read from it here. A *protocol* is a plain dict of the readings
that change which episodes are drawn or how they are scored (field of view rule, distance
floors, start-table reading, distractors, collisions, state, tolerance, horizon, altitude
floor, and where the towns' roads come from); every episode spec carries one, and every run
records it. ``docs/PROTOCOL.md`` sets each reading beside the paper's words.

Presets: ``"default"`` and ``"strict"`` (the whole box in view, banded distance windows,
collisions as failures). Single readings can be changed on top of a preset::

    resolve_protocol("default", fov="box", horizon=200)
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from .. import _core
from ..checks import check_int
from ..errors import InvalidParameterError

CONSTANTS: dict[str, Any] = dict(_core.protocol_constants())

POLICY_FRAME: int = CONSTANTS["POLICY_FRAME"]
HISTORY_FRAMES: int = CONSTANTS["HISTORY_FRAMES"]
CHUNK_LEN: int = CONSTANTS["CHUNK_LEN"]
ACTION_DIM: int = CONSTANTS["ACTION_DIM"]
STATE_DIM: int = CONSTANTS["STATE_DIM"]
TARGET_POSE_DIM: int = CONSTANTS["TARGET_POSE_DIM"]
TICKS_PER_STEP: int = CONSTANTS["TICKS_PER_STEP"]
HORIZON_STEPS: int = CONSTANTS["HORIZON_STEPS"]
TOLERANCE_STEPS: int = CONSTANTS["TOLERANCE_STEPS"]
MAX_HORIZONTAL_STEP_M: float = CONSTANTS["MAX_HORIZONTAL_STEP_M"]
MAX_VERTICAL_STEP_M: float = CONSTANTS["MAX_VERTICAL_STEP_M"]
MAX_YAW_STEP_DEG: float = CONSTANTS["MAX_YAW_STEP_DEG"]
PAPER_LATENCY_S: float = CONSTANTS["PAPER_LATENCY_S"]
PAPER_LATENCY_SAMPLES: int = CONSTANTS["PAPER_LATENCY_SAMPLES"]

PRESETS: tuple[str, ...] = tuple(CONSTANTS["PRESETS"])
# The readings a user may change on top of a preset, with the values each accepts.
CHOICES: dict[str, tuple[str, ...]] = {
    "fov": ("centre", "box"),
    "distractors": ("random", "distinct"),
    "collisions": ("untracked", "fail"),
    "state": ("control-step", "tick"),
    # CARLA's road networks (the paper's towns) or the procedural grid of the specs before them.
    "roads": ("carla", "procedural"),
}
# The start-table readings by name (``--start``).
START_READINGS = {
    "metres": {"scale": 1.0, "origin": "box"},
    "legacy": {"scale": CONSTANTS["LEGACY_START_SCALE"], "origin": "centre"},
}
_WINDOWS = ("nested", "banded")

Protocol = dict[str, Any]


def preset(name: str) -> Protocol:
    """A named preset as a dict.

    Raises:
        InvalidParameterError: `name` is not a preset.
    """
    return json.loads(_core.protocol_preset(name))


def _floors(d_min: Any) -> dict[str, list[float]]:
    """The per-category floors for ``"nested"``, ``"banded"``, one distance or a full dict."""
    if isinstance(d_min, Mapping):
        return {k: [float(x) for x in v] for k, v in d_min.items()}
    if d_min in _WINDOWS:
        return preset("default" if d_min == "nested" else "strict")["d_min"]
    if isinstance(d_min, bool) or not isinstance(d_min, (int, float)):
        raise InvalidParameterError(
            f"invalid d_min {d_min!r}; expected a distance in metres, 'nested' or 'banded'"
        )
    return {"vehicle": [float(d_min)] * 3, "pedestrian": [float(d_min)] * 3}


def resolve_protocol(protocol: str | Mapping[str, Any] | None = None, **overrides: Any) -> Protocol:
    """A validated protocol: a preset name or a full protocol dict, with readings changed.

    Args:
        protocol: ``"default"`` (also for None), ``"strict"``, or a protocol dict (as a spec
            or ``run.json`` records it).
        **overrides: Any field: ``fov`` ("centre" / "box"), ``d_min`` (metres for every
            category, "nested" or "banded"), ``start`` ("metres" / "legacy"), ``distractors``
            ("random" / "distinct"), ``lookalike_keep``, ``generic_phrase``, ``collisions``
            ("untracked" / "fail"), ``state`` ("control-step" / "tick"), ``tolerance``,
            ``horizon``, ``min_altitude``, ``roads`` ("carla" / "procedural"). None leaves a
            field as the preset has it.

    Raises:
        InvalidParameterError: an unknown preset, field or value.
    """
    if protocol is None or isinstance(protocol, str):
        out = preset(protocol or "default")
    elif isinstance(protocol, Mapping):
        # Normalised by the core: a protocol recorded before a field existed gets the value
        # its episodes were drawn with (the procedural roads for one without "roads").
        out = json.loads(_core.validate_protocol(json.dumps(dict(protocol)))[0])
    else:
        raise InvalidParameterError(
            f"invalid protocol {protocol!r}; expected one of {', '.join(PRESETS)} or a dict"
        )
    for key, value in overrides.items():
        if value is None:
            continue
        if key not in out:
            raise InvalidParameterError(
                f"unknown protocol field {key!r}; expected one of {', '.join(sorted(out))}"
            )
        if key in CHOICES and value not in CHOICES[key]:
            raise InvalidParameterError(
                f"invalid {key} {value!r}; expected one of {', '.join(CHOICES[key])}"
            )
        if key in ("tolerance", "horizon"):
            value = check_int(key, value, 1, 10**7)
        elif key in ("lookalike_keep", "generic_phrase", "min_altitude") and (
            isinstance(value, bool) or not isinstance(value, (int, float))
        ):
            raise InvalidParameterError(f"invalid {key} {value!r}; expected a number")
        if key == "d_min":
            value = _floors(value)
        elif key == "start":
            if isinstance(value, str):
                if value not in START_READINGS:
                    raise InvalidParameterError(
                        f"invalid start {value!r}; expected one of {', '.join(START_READINGS)}"
                    )
                value = dict(START_READINGS[value])
        out[key] = value
    text, _label = _core.validate_protocol(json.dumps(out))
    return json.loads(text)


def protocol_label(protocol: Mapping[str, Any]) -> str:
    """``"default"``, ``"strict"`` or ``"custom"``."""
    return _core.validate_protocol(json.dumps(dict(protocol)))[1]


def describe(protocol: Mapping[str, Any]) -> str:
    """One line naming the protocol and its readings, printed under every table."""
    d = protocol["d_min"]
    nested = all(v == 0 for v in d["vehicle"] + d["pedestrian"])
    windows = "nested windows" if nested else f"d_min {d['vehicle']} / {d['pedestrian']} m"
    start = protocol["start"]
    start_text = (
        "start table in metres from the box"
        if start == START_READINGS["metres"]
        else f"start table x{start['scale']:g} from the {start['origin']}"
    )
    return (
        f"Protocol {protocol_label(protocol)}: FOV {protocol['fov']}, {windows}, {start_text}, "
        f"{protocol['distractors']} distractors, collisions {protocol['collisions']}, "
        f"S_t per {protocol['state']}, tolerance {protocol['tolerance']}, "
        f"horizon {protocol['horizon']}, {protocol.get('roads', 'procedural')} roads "
        "(docs/PROTOCOL.md)."
    )
