"""How much of a collection's action chunks low-dimensional inputs explain (no frames).

    python scripts/label_oracle.py data/train [--label action|action.plan]

Fits a ridge regression and a small MLP (scikit-learn, which `[train]` pulls in; 2 x 256,
on 20,000 rows) from the state, the true target pose P_t, the previous row's P_t and the
instruction's distance to the normalised chunk, and prints the held-out MSE (the last 15
episodes) beside the mean predictor's. An upper bound of sorts for a policy that reads the
pose off the frames: what the true pose buys over the state alone (docs/MODEL.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from sklearn.linear_model import Ridge
from sklearn.neural_network import MLPRegressor

HELD_OUT = 15
INPUTS = {
    "state": ["state"],
    "state + distance": ["state", "distance"],
    "pose": ["pose"],
    "state + pose": ["state", "pose"],
    "state + pose + distance": ["state", "pose", "distance"],
    "state + pose + previous pose + distance": ["state", "pose", "previous", "distance"],
}


def _episodes(root: Path, label: str) -> list[dict[str, np.ndarray]]:
    tasks = {}
    for line in (root / "meta/tasks.jsonl").read_text().splitlines():
        row = json.loads(line)
        tasks[row["task_index"]] = row["task"]
    out = []
    columns = ["observation.state", "observation.target_pose", label, "task_index"]
    for f in sorted(root.glob("data/chunk-*/episode_*.parquet")):
        t = pq.read_table(f, columns=columns).to_pydict()
        pose = np.array(t["observation.target_pose"], np.float32)
        words = ("close", "long", "suitable")
        out.append(
            {
                "state": np.array(t["observation.state"], np.float32),
                "pose": pose,
                "previous": np.vstack([pose[:1], pose[:-1]]),
                "distance": np.array(
                    [[w in tasks[k] for w in words] for k in t["task_index"]], np.float32
                ),
                "y": np.array(t[label], np.float32).reshape(len(pose), -1),
            }
        )
    return out


def main() -> None:
    """Prints the held-out MSE of each input set."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--label", default="action", choices=["action", "action.plan"])
    args = parser.parse_args()
    eps = _episodes(args.dataset, args.label)
    train, held = eps[:-HELD_OUT], eps[-HELD_OUT:]

    def stack(part: list[dict[str, np.ndarray]], keys: list[str]) -> np.ndarray:
        return np.concatenate([np.concatenate([e[k] for k in keys], 1) for e in part])

    y, y_held = stack(train, ["y"]), stack(held, ["y"])
    mu, sd = y.mean(0), y.std(0) + 1e-6
    y, y_held = (y - mu) / sd, (y_held - mu) / sd
    print(f"{len(y)} training rows, {len(y_held)} held out; label {args.label}")
    print(f"mean predictor: {float((y_held**2).mean()):.3f}")
    sub = np.random.default_rng(0).choice(len(y), min(20_000, len(y)), replace=False)
    for name, keys in INPUTS.items():
        x, x_held = stack(train, keys), stack(held, keys)
        xm, xs = x.mean(0), x.std(0) + 1e-6
        x, x_held = (x - xm) / xs, (x_held - xm) / xs
        ridge = Ridge(1.0).fit(x, y)
        mlp = MLPRegressor(
            hidden_layer_sizes=(256, 256), max_iter=25, early_stopping=True, random_state=0
        ).fit(x[sub], y[sub])
        errors = [float(((m.predict(x_held) - y_held) ** 2).mean()) for m in (ridge, mlp)]
        print(f"{name:42s} ridge {errors[0]:.3f}  MLP {errors[1]:.3f}", flush=True)


if __name__ == "__main__":
    main()
