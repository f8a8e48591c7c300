"""DAgger: frames the engine renders as the learner flies, labelled with the expert's chunk.

:func:`rollout` flies a :class:`~.policy.TorchPolicy` in a :class:`uavtrack.VecEnv` of the
seen towns (with probability `beta` per world and step the expert flies instead) and records,
for every state reached, the training sample the collected datasets hold: the 4-frame
history, S_t, the instruction, P_t and the privileged expert's chunk from that state as the
label. :class:`AggregatedDataset` keeps the rounds, each saved as one ``.npz`` in the
training folder so that a resumed training reloads exactly what it had.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..benchmark.env import VecEnv
from ..benchmark.policy import PolicyBatch
from ..benchmark.specs import SEEN_TOWNS
from .features import BackboneSession
from .modeling import VisualEncoder
from .policy import TorchPolicy

KEYS = ("images", "state", "actions", "target_pose")


def rollout(
    policy: TorchPolicy,
    steps: int,
    num_envs: int,
    seed: int,
    beta: float = 0.0,
    towns: Sequence[str] = SEEN_TOWNS,
    **spec_options: Any,
) -> dict[str, Any]:
    """Flies the learner and records expert-labelled samples of the states it reaches.

    Args:
        policy: The learner.
        steps: Policy steps per world (episodes that end restart, Gymnasium's autoreset).
        num_envs: Worlds flown at once.
        seed: Seeds the episodes, the noise and the expert / learner choice.
        beta: Probability that the expert's chunk is flown instead of the learner's.
        towns: Where the episodes are drawn (the seen towns: never train on the unseen).
        **spec_options: Passed to the episodes' specs (``horizon``, ...).

    Returns:
        Stacked samples (``images``, ``state``, ``actions`` = the expert's chunks,
        ``target_pose``, ``instruction``) of ``steps * num_envs`` states.
    """
    env = VecEnv(num_envs=num_envs, towns=towns, images=True, **spec_options)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 11])
    out: dict[str, list[Any]] = {k: [] for k in (*KEYS, "instruction")}
    keys = tuple(f"dagger/{i}" for i in range(num_envs))
    for k in range(steps):
        instructions = tuple(json.loads(s)["instruction"] for s in env.world.spec_jsons())
        expert = env.world.expert_actions("expert")
        noise = rng.standard_normal((num_envs, 25, 4)).astype(np.float32)
        batch = PolicyBatch(
            state=obs["state"],
            instructions=instructions,
            keys=keys,
            steps=np.full(num_envs, k, dtype=np.int64),
            images=obs["images"],
            noise=noise,
        )
        learner, _ = policy.run(batch)
        flown = np.where((rng.random(num_envs) < beta)[:, None, None], expert, learner)
        for key, value in (("images", obs["images"]), ("state", obs["state"]),
                           ("actions", expert), ("target_pose", obs["target_pose"])):  # fmt: skip
            out[key].append(np.array(value, copy=True))
        out["instruction"].extend(instructions)
        obs, *_ = env.step(flown.astype(np.float32))
    stacked: dict[str, Any] = {k: np.concatenate(out[k]) for k in KEYS}
    stacked["instruction"] = list(out["instruction"])
    return stacked


class AggregatedDataset:
    """The DAgger rounds so far, in memory and as ``round-NNN.npz`` files in a folder.

    Args:
        folder: Where the rounds are saved (and read back by a resumed training).
        encoder: With a frozen backbone (``train.cache_features``), each round's frames
            are kept in memory as the backbone's ``features`` instead of ``images``
            (:mod:`.features`); the files keep the frames.
    """

    def __init__(self, folder: str | Path, encoder: VisualEncoder | None = None) -> None:
        self.folder = Path(folder)
        self.backbone = BackboneSession(encoder) if encoder is not None else None
        self.rounds: list[dict[str, Any]] = []
        self.starts = np.zeros(1, dtype=np.int64)

    def __len__(self) -> int:
        return int(self.starts[-1])

    def add(self, samples: dict[str, Any]) -> Path:
        """Appends a round (as :func:`rollout` returns it) and writes it to the folder."""
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"round-{len(self.rounds):03d}.npz"
        tmp = path.with_suffix(".tmp.npz")
        arrays = {k: samples[k] for k in KEYS}
        np.savez(tmp, instruction=np.asarray(samples["instruction"], dtype=str), **arrays)
        tmp.replace(path)
        self._append(samples)
        return path

    def _append(self, samples: dict[str, Any]) -> None:
        if self.backbone is not None:
            images = samples.pop("images")
            flat = self.backbone(images.reshape(-1, *images.shape[2:]))
            samples["features"] = flat.reshape(*images.shape[:2], *flat.shape[1:])
        self.rounds.append(samples)
        self.starts = np.append(self.starts, self.starts[-1] + len(samples["state"]))

    def load(self, count: int) -> None:
        """Reads the first `count` rounds back from the folder (a resumed training)."""
        for n in range(count):
            with np.load(self.folder / f"round-{n:03d}.npz") as f:
                samples: dict[str, Any] = {k: f[k] for k in KEYS}
                samples["instruction"] = [str(s) for s in f["instruction"]]
            self._append(samples)

    def batch(self, indices: Sequence[int] | np.ndarray) -> dict[str, Any]:
        """Samples `indices` stacked, as the other training datasets."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        r = np.searchsorted(self.starts, idx, side="right") - 1
        local = idx - self.starts[r]
        keys = [k for k in self.rounds[0] if k != "instruction"] if self.rounds else []
        out: dict[str, Any] = {
            k: np.stack([self.rounds[int(a)][k][int(b)] for a, b in zip(r, local, strict=True)])
            for k in keys
        }
        out["instruction"] = [
            self.rounds[int(a)]["instruction"][int(b)] for a, b in zip(r, local, strict=True)
        ]
        return out

    def fingerprint(self) -> dict[str, Any]:
        """Rounds and rows so far."""
        return {"kind": "dagger", "rounds": len(self.rounds), "rows": len(self)}
