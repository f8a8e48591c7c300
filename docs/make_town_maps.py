"""Renders the towns on CARLA's road networks for docs/ (``python docs/make_town_maps.py``).

Writes ``docs/images/towns/``: a top-down map of each of the eight towns, a sheet of all eight,
and camera views (800x600, 2x2 antialiasing) from three towns, each with its instruction.
"""

from __future__ import annotations

import json
from pathlib import Path

from make_examples import find_spec
from PIL import Image, ImageDraw

import uavtrack
from uavtrack import _core

OUT = Path(__file__).resolve().parent / "images" / "towns"
MAP_SIZE = 1024
# (town, seed, target, distance, kind wanted): a highway, a rural road, a downtown.
VIEWS = [
    ("Town04", 2, "vehicle", "far", "car"),
    ("Town07", 4, "vehicle", "suitable", "car"),
    ("Town10HD", 7, "pedestrian", "suitable", "adult"),
]


def sheet(maps: list[tuple[str, Image.Image]], side: int = 512, columns: int = 4) -> Image.Image:
    """The maps side by side with their names, `columns` to a row."""
    label = 20
    rows = -(-len(maps) // columns)
    out = Image.new("RGB", (columns * side, rows * (side + label)), "white")
    draw = ImageDraw.Draw(out)
    for i, (name, image) in enumerate(maps):
        x, y = (i % columns) * side, (i // columns) * (side + label)
        out.paste(image.resize((side, side), Image.Resampling.LANCZOS), (x, y + label))
        draw.text((x + 6, y + 4), name, fill="black")
    return out


def main() -> None:
    """Writes the eight maps, the sheet and the three views, and an index."""
    OUT.mkdir(parents=True, exist_ok=True)
    maps = []
    for town in uavtrack.ALL_TOWNS:
        spec = uavtrack.sample_spec(town, 0, "vehicle", "suitable", roads="carla")
        image = Image.fromarray(_core.World(json.dumps(spec)).render_topdown(MAP_SIZE))
        image.save(OUT / f"carla_{town}.png")
        maps.append((town, image))
        print(f"carla_{town}.png")
    sheet(maps).save(OUT / "carla_towns.png")
    index = []
    for town, seed, target, distance, kind in VIEWS:
        spec = find_spec(town, seed, target, distance, kind, roads="carla")
        world = _core.World(json.dumps(spec))
        Image.fromarray(world.render(True, True)).save(OUT / f"carla_view_{town}.png")
        index.append(f"- `carla_view_{town}.png`: {spec['instruction']} (seed {spec['seed']})")
        print(index[-1])
    (OUT / "README.md").write_text(
        "# The towns on CARLA's road networks\n\nRendered by `python docs/make_town_maps.py` "
        "(`--roads carla`): `carla_<town>.png` is each town from above (the magenta ring marks "
        "an episode's target), `carla_towns.png` all eight side by side.\n\n"
        + "\n".join(index)
        + "\n"
    )


if __name__ == "__main__":
    main()
