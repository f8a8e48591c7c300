"""The paper's attention figure for an export: where the instruction looks in the frame.

Flies validation episodes (seen towns, ``--seed`` 1000 on: neither the suites' episodes nor
the collection's) with an export of the reference model and, at a few steps of each, draws
the instruction tokens' attention over the current frame's visual tokens (averaged over the
heads, the instruction's tokens and the last fusion layers; ``uavtrack.model.attention``)
over the frame, with the target's box outlined in magenta.

It also measures, over every step of those episodes where the target is in the frame, how
much of that attention falls on the tokens that the target's box covers, against those
tokens' share of the frame: a ratio of 1 is attention spread evenly, above 1 means the
instruction looks at the target's place. The same ratio for the box mirrored left to right
is the control: attention that only favours the middle of the frame scores the same on both.
Both are also given over the steps where the box's centre is more than one token's width off
the frame's vertical midline, where the two boxes cover different tokens.
Writes the sheet (PNG) and the figures (JSON beside it).
Needs ``onnx`` (``[train]`` or ``[test]``):

    python scripts/attention_maps.py POLICY.onnx --out docs/images/attention.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from uavtrack.benchmark.env import TrackingEnv
from uavtrack.benchmark.plots import OUTLINE_COLOR, outline_box
from uavtrack.benchmark.policy import PolicyBatch
from uavtrack.benchmark.protocol import CHOICES
from uavtrack.benchmark.specs import DISTANCES, SEEN_TOWNS, TARGET_TYPES
from uavtrack.model.attention import FusionAttention, overlay, tile_rows

CAPTION_PX = 16
# The attention ratios: on the target's box and on its mirror image, over every step with the
# target in view and over the steps with it off the frame's middle.
MEASURES = (
    "target_ratio",
    "mirrored_ratio",
    "off_centre_target_ratio",
    "off_centre_mirrored_ratio",
)


def covered_cells(bbox: list[float], side: int, size: int) -> np.ndarray:
    """A boolean ``[side, side]`` mask of the grid cells that the box touches.

    A box reaching past the frame keeps at least its cell at the frame's edge.
    """
    cell = size / side

    def index(v: float) -> int:
        return min(max(int(v // cell), 0), side - 1)

    mask = np.zeros((side, side), bool)
    mask[index(bbox[1]) : index(bbox[3]) + 1, index(bbox[0]) : index(bbox[2]) + 1] = True
    return mask


def target_ratio(grid: np.ndarray, bbox: list[float], size: int) -> float:
    """The attention's share on the box's cells over those cells' share of the frame."""
    mask = covered_cells(bbox, grid.shape[0], size)
    return float(grid[mask].sum() / grid.sum()) / (mask.sum() / mask.size)


def _caption(img: Image.Image, text: str) -> Image.Image:
    out = Image.new("RGB", (img.width, img.height + CAPTION_PX), "white")
    out.paste(img, (0, CAPTION_PX))
    ImageDraw.Draw(out).text((2, 1), text, fill=(30, 30, 30), font=ImageFont.load_default(11))
    return out


def fly(policy: FusionAttention, seed: int, target: str, distance: str, steps: set[int],
        horizon: int, layers: int, roads: str | None) -> dict:  # fmt: skip
    """One episode: the tiles at `steps` and the target ratio at every step in view."""
    env = TrackingEnv(towns=SEEN_TOWNS, target_types=[target], distances=[distance], roads=roads)
    obs, info = env.reset(seed=seed)
    noise = np.random.default_rng(seed)
    tiles, shares = [], []
    ratios: dict[str, list[float]] = {k: [] for k in MEASURES}
    for step in range(horizon):
        batch = PolicyBatch(
            state=obs["state"][None], instructions=(env.instruction,), keys=("a",),
            steps=np.array([step]), images=obs["images"][None],
            noise=noise.standard_normal((1, 25, 4)).astype(np.float32),
        )  # fmt: skip
        # one call of the graph: the actions flown and the attention drawn
        actions, _, attention, mask = policy.attention(batch)
        grid, share = policy.frame_map(attention, mask, layers)
        frame, bbox = obs["images"][-1], info.get("bbox_policy")
        shares.append(float(share[0]))
        if bbox is not None:
            size = frame.shape[1]
            mirror = [size - bbox[2], bbox[1], size - bbox[0], bbox[3]]
            pair = (target_ratio(grid[0], list(bbox), size), target_ratio(grid[0], mirror, size))
            off = abs((bbox[0] + bbox[2]) / 2 - size / 2) > size / grid.shape[-1]
            for prefix in ("", "off_centre_") if off else ("",):
                ratios[f"{prefix}target_ratio"].append(pair[0])
                ratios[f"{prefix}mirrored_ratio"].append(pair[1])
        if step in steps:
            img = overlay(frame, grid[0])
            box = outline_box(bbox, frame.shape) if bbox is not None else None
            if box is not None:
                ImageDraw.Draw(img).rectangle(box, outline=OUTLINE_COLOR)
            tiles.append(_caption(img, f"step {step}: {100 * share[0]:.0f}% on the frame"))
        obs, _, terminated, truncated, info = env.step(actions[0])
        if terminated or truncated:
            break
    return {"instruction": env.instruction, "town": env.spec_dict["town"], "steps": step + 1,
            "tiles": tiles, "ratios": ratios, "shares": shares}  # fmt: skip


def _bootstrap(values: list[float], seed: int = 0) -> list[float]:
    """The 95% percentile bootstrap interval of the mean (2,000 resamples)."""
    v = np.asarray(values)
    means = np.random.default_rng(seed).choice(v, (2000, len(v))).mean(1)
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def main() -> int:
    """Flies the episodes, writes the sheet and the figures."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("policy", help="an export of the reference model (uavtrack export)")
    p.add_argument("--out", default="attention.png", help="the PNG sheet (JSON beside it)")
    p.add_argument("--seed", type=int, default=1000, help="the first episode's seed")
    p.add_argument("--steps", default="0,5,10,20", help="the steps drawn, a comma list")
    p.add_argument("--horizon", type=int, default=60, help="steps flown per episode at most")
    p.add_argument("--layers", type=int, default=2, help="the last fusion layers averaged")
    p.add_argument("--roads", choices=CHOICES["roads"], help="road source (the protocol's default)")
    p.add_argument(
        "--per-cell",
        type=int,
        default=4,
        help="episodes measured per cell (the first of each is drawn)",
    )
    args = p.parse_args()
    steps = {int(s) for s in args.steps.split(",")}
    policy = FusionAttention(args.policy, threads=2)
    rows, episodes = [], []
    cells = [(t, d) for t in TARGET_TYPES for d in DISTANCES]
    for k, (target, distance) in enumerate(c for c in cells for _ in range(args.per_cell)):
        drawn = k % args.per_cell == 0
        ep = fly(policy, args.seed + k, target, distance, steps if drawn else set(),
                 args.horizon, args.layers, args.roads)  # fmt: skip
        if drawn:
            title = Image.new("RGB", (224, 224), "white")
            ImageDraw.Draw(title).multiline_text(
                (6, 80), f"{ep['town']}\n{ep['instruction']}".replace(" at ", "\nat "),
                fill=(30, 30, 30), font=ImageFont.load_default(13),
            )  # fmt: skip
            rows.append([_caption(title, f"{target}, {distance}"), *ep["tiles"]])
        episodes.append(
            {k: ep[k] for k in ("instruction", "town", "steps")}
            | {k: float(np.mean(v)) if v else None for k, v in ep["ratios"].items()}
            | {"off_centre_steps": len(ep["ratios"]["off_centre_target_ratio"]),
               "frame_share": float(np.mean(ep["shares"]))}
        )  # fmt: skip
        print(episodes[-1], flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tile_rows(rows).save(out)
    report: dict = {"policy": policy.name, "seed": args.seed, "layers": args.layers}
    for key in (*MEASURES, "frame_share"):
        values = [e[key] for e in episodes if e[key] is not None]
        report[key] = float(np.mean(values)) if values else None
        report[f"{key}_ci"] = _bootstrap(values) if values else None
        report[f"{key}_episodes"] = len(values)
    report["episodes"] = episodes
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {out} and {out.with_suffix('.json')}")
    for key in (*MEASURES, "frame_share"):
        if report[key] is not None:
            ci = np.round(report[f"{key}_ci"], 2).tolist()
            print(f"{key}: {report[key]:.2f} {ci} over {report[f'{key}_episodes']} episodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
