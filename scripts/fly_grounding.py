"""Fly the servo on a grounding head's pose and measure the head along its own flights.

    python scripts/fly_grounding.py runs/grounding [--suite seen] [--seed 1000]
        [--episodes-per-cell 8] [--coast 5] [--out runs/grounding/flight-seen]
        [--beta 0.3 --record runs/grounding/round-1.npz]

With ``--record``, every second step's backbone features, label, true pose and instruction
go to an on-line round for training (DAgger for the perception: the head flies, the engine
labels); ``--beta`` flies that share of the steps on the true pose instead, so that the
flights reach further. Rounds are flown on their own seeds (e.g. 2000 + n), never the
validation or the evaluation suites' ones.

The episodes are validation episodes: the suite's towns and cells with their own seed
(``--seed``, not the evaluation suites' 0), so that choosing a head on them never looks at
the suites. Per step it logs whether the head's top cell is the target's (or a neighbour),
"not in view" while in view, the pose error, the target's size and range, and how long the
head's wrong spells last (top cell more than one cell off, or "not in view", while in view);
then SR and ATF. Writes ``flight.json`` and ``flight.md`` in ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import uavtrack
from uavtrack import PolicyBatch, PolicyInputs
from uavtrack.benchmark.servo import ServoPolicy
from uavtrack.model.grounding import ABSENT, box_cells, box_sizes, neighbours
from uavtrack.model.grounding_training import GroundingPolicy, frame_metrics


class TruthSometimes:
    """The head's pose, or with probability `beta` per step the true one (a DAgger mix)."""

    def __init__(self, head: GroundingPolicy, beta: float, rng: np.random.Generator) -> None:
        self.head, self.beta, self.rng = head, beta, rng
        self.name = head.name
        self.inputs = PolicyInputs(images=True, privileged=beta > 0)

    def run(self, batch: PolicyBatch) -> tuple[np.ndarray, np.ndarray]:
        """As the head, the pose replaced by the truth on a `beta` share of the calls."""
        actions, pose = self.head.run(batch)
        if self.beta and self.rng.random() < self.beta and batch.target_pose is not None:
            pose = np.asarray(batch.target_pose, np.float32)
        return actions, pose


def main() -> None:
    """Flies the episodes and writes the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run")
    ap.add_argument("--suite", default="seen")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--episodes-per-cell", type=int, default=8)
    ap.add_argument("--coast", type=int, default=5)
    ap.add_argument("--out")
    ap.add_argument("--beta", type=float, default=0.0)
    ap.add_argument("--record", help="an .npz to record the flights' rows into")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(2)
    out = Path(a.out or Path(a.run) / f"flight-{a.suite}")
    out.mkdir(parents=True, exist_ok=True)
    head = GroundingPolicy(a.run)
    classes: list[int] = []
    labels: list[int] = []
    truth: list[np.ndarray] = []
    est: list[np.ndarray] = []
    sizes: list[float] = []
    results = []
    rng = np.random.default_rng(a.seed)
    fields = ("coarse", "fine", "labels", "poses", "sizes", "texts")
    record: dict[str, list] = {k: [] for k in fields}
    episodes = uavtrack.build_suite(a.suite, episodes_per_cell=a.episodes_per_cell, seed=a.seed)
    for e in tqdm(episodes, disable=a.no_progress, unit="ep"):
        servo = ServoPolicy(pose=TruthSometimes(head, a.beta, rng), coast=a.coast)
        env = uavtrack.TrackingEnv(images=True)
        obs, info = env.reset(options={"spec": e.spec})
        done, step = False, 0
        while not done:
            batch = uavtrack.PolicyBatch(
                state=obs["state"][None].astype(np.float32),
                instructions=(e.spec["instruction"],),
                keys=(e.key,),
                steps=np.array([step]),
                images=obs["images"][None],
                target_pose=obs["target_pose"][None].astype(np.float32),
            )
            chunk, _ = servo.run(batch)
            raw = head.last_scores.argmax(1)[0].item()
            box = info.get("bbox_policy")
            in_view = box is not None and info["in_fov"] and info["visible_fraction"] > 0
            b = np.asarray(box if in_view else (0, 0, 0, 0), np.float32)[None]
            classes.append(int(raw))
            labels.append(int(box_cells(b)[0]))
            sizes.append(float(box_sizes(b)[0]))
            truth.append(np.asarray(obs["target_pose"], np.float32))
            est.append(head.last_pose[0])
            if a.record and step % 2 == 0 and head.last_features is not None:
                record["coarse"].append(head.last_features[0][0])
                record["fine"].append(head.last_features[1][0])
                record["labels"].append(labels[-1])
                record["poses"].append(truth[-1])
                record["sizes"].append(sizes[-1])
                record["texts"].append(e.spec["instruction"])
            obs, _, term, trunc, info = env.step(chunk[0])
            done, step = term or trunc, step + 1
        results.append(env.result())
        labels.append(-1)  # an episode boundary for the spells below
        classes.append(-1)
        sizes.append(0.0)
        truth.append(np.full(4, np.nan, np.float32))
        est.append(np.full(4, np.nan, np.float32))
    lab, cls = np.asarray(labels), np.asarray(classes)
    keep = lab >= 0
    m = frame_metrics(lab[keep], cls[keep], np.stack(truth)[keep], np.stack(est)[keep],
                      np.asarray(sizes)[keep])  # fmt: skip
    # Wrong spells: consecutive in-view steps whose top cell is not the target's or a neighbour.
    bad = (lab >= 0) & (lab < ABSENT) & ~neighbours(cls, lab)
    spells, run = [], 0
    for x in bad:
        if x:
            run += 1
        elif run:
            spells.append(run)
            run = 0
    spells_a = np.asarray(spells or [0])
    is_cell = (cls >= 0) & (cls < ABSENT)
    jumps = is_cell[1:] & is_cell[:-1]  # consecutive steps that both name a cell
    far = ~neighbours(cls[1:], cls[:-1])
    m["spells"] = {
        "count": len(spells),
        "mean_steps": float(spells_a.mean()),
        "p90_steps": float(np.percentile(spells_a, 90)),
        "max_steps": int(spells_a.max()),
        "share_of_bad_steps_in_spells_of_5_or_more": float(
            spells_a[spells_a >= 5].sum() / max(1, spells_a.sum())
        ),
        "top_cell_jumps_per_step": float((jumps & far).sum() / max(1, jumps.sum())),
    }
    summary = uavtrack.summarize(results)
    m["closed_loop"] = {
        "policy": f"servo:pose={head.name},coast={a.coast}",
        "episodes": summary["overall"]["episodes"],
        "sr": summary["overall"]["sr"],
        "sr_ci": summary["overall"]["sr_ci"],
        "atf": summary["overall"]["atf"],
        "atf_ci": summary["overall"]["atf_ci"],
        "by_cell": {k: {"sr": v["sr"], "atf": v["atf"]} for k, v in summary["by_cell"].items()},
    }
    m["closed_loop"]["beta"] = a.beta
    keep = ("town", "target_type", "distance", "steps", "tracked_steps", "success")
    keep += ("termination", "collision", "contact_steps", "lookalikes")
    m["episodes"] = [{k: r[k] for k in keep} for r in results]
    (out / "flight.json").write_text(json.dumps(m, indent=1) + "\n")
    if a.record:
        # Written whole, then renamed: a round cut short leaves no file that looks complete.
        part = Path(a.record).with_suffix(".part.npz")
        np.savez(part, **{k: np.asarray(v) for k, v in record.items()})
        part.replace(a.record)
        print(f"recorded {len(record['labels'])} rows into {a.record}")
    print(json.dumps(m, indent=1))


if __name__ == "__main__":
    main()
