"""Renders the example images in docs/ (``python docs/make_examples.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

import uavtrack
from uavtrack import _core

OUT = Path(__file__).resolve().parent / "images"

# (file, town, seed, target, distance, weather overrides, kind wanted)
EXAMPLES = [
    ("day_car", "Town05", 3, "vehicle", "suitable", {"sun_altitude_angle": 55.0}, "car"),
    (
        "dusk_motorcycle",
        "Town10HD",
        21,
        "vehicle",
        "close",
        {"sun_altitude_angle": 4.0, "precipitation": 0.0},
        "orange motorcycle",
    ),
    ("night_car", "Town03", 5, "vehicle", "close", {"sun_altitude_angle": -5.0}, "car"),
    (
        "fog_bicycle",
        "Town02",
        8,
        "vehicle",
        "close",
        {"fog_density": 30.0, "fog_distance": 100.0, "sun_altitude_angle": 35.0},
        "red bicycle",
    ),
    (
        "rain_pedestrian",
        "Town07",
        4,
        "pedestrian",
        "suitable",
        {"precipitation": 40.0, "wetness": 10.0, "sun_altitude_angle": 30.0},
        "adult",
    ),
    (
        "day_child",
        "Town10HD",
        7,
        "pedestrian",
        "close",
        {"sun_altitude_angle": 40.0, "precipitation": 0.0},
        "child",
    ),
]


def find_spec(
    town: str,
    seed: int,
    target: str,
    distance: str,
    kind: str | None,
    candidates: int = 8,
    roads: str | None = None,
) -> dict:
    """The spec whose target of `kind` (car, bicycle, child, ...) shows best.

    Of the first `candidates` specs from `seed` with such a target, the one whose target covers
    the most pixels of the native frame: a reader should find the target from the instruction.
    `roads` is the protocol's road source (its default if None).
    """
    found = []
    for s in range(seed, seed + 400):
        spec = uavtrack.sample_spec(town, s, target, distance, generic_phrase=0.0, roads=roads)
        phrase = spec["phrase"]
        if kind is None or kind in phrase or (kind == "car" and phrase.endswith("vehicle")):
            world = _core.World(json.dumps(spec))
            ids = world.render_buffers(True, False)["ids"]
            found.append((int((ids == world.target_index + 1).sum()), -s, spec))
            if len(found) == candidates:
                break
    if not found:
        raise RuntimeError(f"no {kind} target found in {town}")
    return max(found, key=lambda f: f[:2])[2]


def main() -> None:
    """Writes the native and policy frames of each example, and a top-down map."""
    OUT.mkdir(parents=True, exist_ok=True)
    index = []
    for name, town, seed, target, distance, weather, kind in EXAMPLES:
        spec = find_spec(town, seed, target, distance, kind)
        spec["weather"].update(weather)
        world = _core.World(json.dumps(spec))
        Image.fromarray(world.render(True, True)).save(OUT / f"{name}.png")
        Image.fromarray(world.render(False, False)).save(OUT / f"{name}_224.png")
        index.append((name, spec["instruction"]))
        print(f"{name}: {spec['instruction']} ({town}, seed {spec['seed']})")
    world = _core.World(json.dumps(find_spec("Town05", 3, "vehicle", "suitable", "car")))
    Image.fromarray(world.render_topdown(1024)).save(OUT / "topdown_Town05.png")
    grid = [np.asarray(Image.open(OUT / f"{n}_224.png")) for n, _ in index]
    Image.fromarray(
        np.concatenate([np.concatenate(grid[:3], 1), np.concatenate(grid[3:], 1)], 0)
    ).save(OUT / "policy_frames.png")
    (OUT / "README.md").write_text(
        "# Example camera views\n\nRendered by `python docs/make_examples.py`; native 800x600 "
        "with 2x2 antialiasing, and the 224x224 policy frames.\n\n"
        + "\n".join(f"- `{n}.png`: {i}" for n, i in index)
        + "\n- `topdown_Town05.png`: `uavtrack render --topdown` of Town05.\n"
    )


if __name__ == "__main__":
    main()
