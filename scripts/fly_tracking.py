"""Record an on-line round of the tracking model: it flies, the engine labels (DAgger).

    python scripts/fly_tracking.py runs/tracking-v1 --seed 3000 [--envs 8] [--steps 2000]
        [--beta 0.2] [--out runs/tracking-v1/round-1.npz]

The model flies `--envs` worlds of the seen towns for `--steps` steps each (episodes drawn
from `--seed`, autoreset; never the validation seed 1000 nor the suites' 0); with
probability `--beta` per world and step the expert's chunk is flown instead. Every state is
recorded with what the model read of it and the expert's plan from it as the label: the
arrays ``scripts/tracking.py --rounds`` trains on. Writes beside the round (``.json``) the
head's figures along these flights, by the target's size and range, and how its answer holds
over time (jumps away from the target, wrong spells; ``--beta 0``: the
model's own flights alone; ``--unseen``: on the unseen towns, the figures only).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import uavtrack
from uavtrack.benchmark.specs import SEEN_TOWNS, UNSEEN_TOWNS
from uavtrack.model.grounding import box_cells, box_sizes
from uavtrack.model.grounding_training import frame_metrics, spell_metrics
from uavtrack.model.tracking_training import ARRAYS, TrackingRunner, load_tracking


def main() -> None:
    """Flies and writes the round."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--beta", type=float, default=0.2)
    ap.add_argument("--out")
    ap.add_argument(
        "--unseen", action="store_true", help="fly the unseen towns: the measures only, no round"
    )
    a = ap.parse_args()
    if a.seed in (0, 1000):
        raise SystemExit("fly_tracking: seeds 0 (the suites) and 1000 (validation) are kept out")
    torch.set_num_threads(2)
    out = Path(a.out or Path(a.run) / f"round-{a.seed}.npz")
    model, _ = load_tracking(a.run)
    runner = TrackingRunner(model)
    towns = UNSEEN_TOWNS if a.unseen else SEEN_TOWNS
    env = uavtrack.VecEnv(num_envs=a.envs, towns=towns, images=True)
    obs, info = env.reset(seed=a.seed)
    rng = np.random.default_rng([a.seed, 7])
    record: dict[str, list[np.ndarray]] = {k: [] for k in (*ARRAYS, "classes", "sizes", "episode")}
    episode = np.zeros(a.envs, dtype=np.int64)  # each world's episode count, for the spells
    tracked = 0
    for _ in tqdm(range(a.steps), unit="step"):
        plan = env.expert_actions("expert", plan=True)
        noise = rng.standard_normal((a.envs, 25, 4)).astype(np.float32)
        texts = [str(t) for t in info["instruction"]]
        actions, arrays = runner(obs["images"][:, -1], obs["state"], texts, noise)
        in_view = info["in_fov"] & (info["visible_fraction"] > 0)
        boxes = np.where(in_view[:, None], np.nan_to_num(info["bbox_policy"]), 0.0)
        for k, v in arrays.items():
            record[k].append(v)
        record["labels"].append(box_cells(boxes))
        record["sizes"].append(box_sizes(boxes))
        record["truth"].append(np.asarray(obs["target_pose"], np.float32))
        record["state"].append(np.asarray(obs["state"], np.float32))
        record["plan"].append(plan)
        record["episode"].append(episode.copy())
        # The expert's share flies its plan (calling the expert twice would move it on).
        flown = np.where((rng.random(a.envs) < a.beta)[:, None, None], plan, actions)
        obs, reward, terminated, truncated, info = env.step(flown.astype(np.float32))
        episode += terminated | truncated
        tracked += int(reward.sum())
    d = {k: np.concatenate(v) for k, v in record.items()}
    rows = a.steps * a.envs
    if not a.unseen:  # the unseen towns are never trained on: no round is written
        part = out.with_suffix(".part.npz")
        np.savez(part, **d)
        part.replace(out)
        print(f"recorded {rows} rows into {out}")
    print(f"tracked {tracked / rows:.1%} of the {rows} steps")
    # The head along these flights, by the target's size and range (as fly_grounding.py).
    m = frame_metrics(d["labels"], d["classes"], d["truth"], d["pose"], d["sizes"])
    grid = (a.steps, a.envs)
    m["spells"] = spell_metrics(
        d["labels"].reshape(grid), d["classes"].reshape(grid), d["episode"].reshape(grid)
    )
    m["beta"], m["seed"], m["rows"], m["tracked_share"] = a.beta, a.seed, rows, tracked / rows
    out.with_suffix(".json").write_text(json.dumps(m, indent=1) + "\n")
    print(json.dumps(m["all"]))


if __name__ == "__main__":
    main()
