"""Fly the zero-shot suite's episodes with their base prompts: the pair of the zero-shot measure.

    python scripts/zero_shot_base.py vla [--batch 8] [--out results]

Every episode of the zero-shot suite (the same keys, starts and targets), its unseen
instruction replaced by the seen prompt it derives from (the paper's table), is flown by
POLICY into ``OUT/NAME-zero-shot-base``; the run's ``instruction`` fields still name the
zero-shot prompts, which the policy never saw. Beside ``uavtrack evaluate POLICY --suite
zero-shot`` it prints the zero-shot SR and ATF as a share of the base prompts' on the same
episodes, paired by key; ``uavtrack report`` of both runs gives the paired tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

import uavtrack
from uavtrack.benchmark.policy import load_policy
from uavtrack.benchmark.prompts import zero_shot_prompts


class BasePrompts:
    """`inner` given each zero-shot instruction's base prompt instead."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = f"{inner.name}-base"
        self.source = getattr(inner, "source", inner.name)
        self.inputs = inner.inputs
        self.base = {p.text: p.base for p in zero_shot_prompts()}

    def run(self, batch: uavtrack.PolicyBatch) -> Any:
        """The inner policy's answer to the base prompts."""
        texts = tuple(self.base.get(t, t) for t in batch.instructions)
        return self.inner.run(dataclasses.replace(batch, instructions=texts))


def main() -> None:
    """Flies both runs (resuming) and prints the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("policy")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--out", default="results")
    a = ap.parse_args()
    inner = load_policy(a.policy)
    runs = {}
    for name, policy in (("zero-shot", inner), ("base", BasePrompts(inner))):
        runs[name] = uavtrack.evaluate(
            policy,
            "zero-shot",
            batch=a.batch,
            out=a.out,
            run=f"{inner.name}-zero-shot" + ("-base" if name == "base" else ""),
            resume=True,
            progress=False,
        )
    by_key = {n: {e["key"]: e for e in r.episodes} for n, r in runs.items()}
    keys = sorted(set(by_key["zero-shot"]) & set(by_key["base"]))
    out: dict[str, Any] = {"episodes": len(keys)}
    for field, label in (("success", "sr"), ("tracked_steps", "atf")):
        zs = np.array([float(by_key["zero-shot"][k][field]) for k in keys])
        base = np.array([float(by_key["base"][k][field]) for k in keys])
        ratio = float(zs.mean() / base.mean()) if base.mean() > 0 else None  # none of 0
        out[label] = {"zero_shot": float(zs.mean()), "base": float(base.mean()), "ratio": ratio}
    path = Path(a.out) / f"{inner.name}-zero-shot-base" / "ratio.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
