"""Training the tracking model's expert on the frozen head's outputs (``scripts/tracking.py``).

The backbone and the grounding head are frozen, so what the expert reads of a frame (the
context map, the head's estimate and its confidence, the instruction's pooled vector) is
computed once per row from the cached grounding features (:func:`tracking_rows`); the
expert and the fusion then train on those in seeded epochs, a checkpoint after each, and a
killed run resumes at its last epoch to the same weights. The label is the expert's plan.
Rounds flown by the model itself (``scripts/fly_tracking.py``) hold the same arrays.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from ..data import open_dataset
from .epochs import EpochCheckpoint
from .grounding import ABSENT
from .grounding_training import FeatureSession, GroundingRows, Instructions
from .modeling import flow_pair, sample_time
from .normalization import compute_stats
from .tracking import TEXT_TOKENS, TrackingConfig, TrackingVLA

ARRAYS = ("context", "pose", "confidence", "instruction", "labels", "truth", "state", "plan")


@dataclass(frozen=True)
class TrackingTrainConfig:
    """A tracking run: the head it reads, its data and schedule, and the architecture."""

    head: str
    train: tuple[str, ...]
    rounds: tuple[str, ...] = ()
    init: str = ""  # a tracking run to start from (its weights and statistics): a DAgger round
    model: TrackingConfig = field(default_factory=TrackingConfig)
    epochs: int = 10
    batch: int = 64
    lr: float = 1e-3
    seed: int = 0


def load_head(model: TrackingVLA, head_run: str | Path) -> None:
    """Loads a grounding run's head (``latest.pt`` of ``scripts/grounding.py``) into `model`."""
    p = Path(head_run)
    ck = torch.load(p / "latest.pt" if p.is_dir() else p, map_location="cpu", weights_only=False)
    if int(ck["config"]["width"]) != model.cfg.head_width:
        raise ValueError(
            f"{head_run}: a head of width {ck['config']['width']}; the model's is "
            f"{model.cfg.head_width}"
        )
    language = bool(ck["config"].get("language", True))
    if language != model.cfg.read_language:
        raise ValueError(
            f"{head_run}: a head trained {'with' if language else 'without'} language; the "
            f"model has read_language={model.cfg.read_language}"
        )
    model.head.load_state_dict(ck["head"])


@torch.no_grad()
def head_outputs(
    model: TrackingVLA,
    coarse: np.ndarray,
    fine: np.ndarray,
    tokens: torch.Tensor,
    mask: torch.Tensor,
) -> dict[str, np.ndarray]:
    """:meth:`TrackingVLA.read` on numpy maps, as numpy (the context as float16)."""
    context, classes, pose, confidence, instruction = model.read(
        torch.from_numpy(np.asarray(coarse)), torch.from_numpy(np.asarray(fine)), tokens, mask
    )
    return {
        "context": context.numpy().astype(np.float16),
        "pose": pose.numpy(),
        "confidence": confidence.numpy(),
        "instruction": instruction.numpy(),
        "classes": classes.numpy(),  # the winning cell (or ABSENT): for the measures only
    }


def tracking_rows(
    model: TrackingVLA,
    rows: GroundingRows,
    instructions: Instructions,
    batch: int = 256,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """The arrays of :data:`ARRAYS` for a collection's grounding rows."""
    cols = open_dataset(rows.path).columns
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ARRAYS[:4]}
    bar = tqdm(range(0, len(rows), batch), desc=f"head {rows.path.name}", disable=not progress)
    for lo in bar:
        hi = lo + batch
        tokens, mask = instructions.of(rows.text_ids[lo:hi])
        out = head_outputs(model, rows.coarse[lo:hi], rows.fine[lo:hi], tokens, mask)
        for k in parts:
            parts[k].append(out[k])
    d = {k: np.concatenate(v) for k, v in parts.items()}
    d["labels"], d["truth"] = rows.labels, rows.poses
    d["state"] = cols["state"][rows.rows].astype(np.float32)
    d["plan"] = cols["plan"][rows.rows].astype(np.float32)
    return d


def load_round(path: str | Path) -> dict[str, np.ndarray]:
    """A round recorded along the model's own flights (the arrays of :data:`ARRAYS`)."""
    with np.load(path) as z:
        missing = [k for k in ARRAYS if k not in z]
        if missing:
            raise ValueError(f"{path} is not a tracking round: it lacks {missing}")
        return {k: z[k] for k in ARRAYS}


def concat(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The parts' arrays end to end."""
    return {k: np.concatenate([p[k] for p in parts]) for k in ARRAYS}


def flight_estimate(
    model: TrackingVLA, d: dict[str, torch.Tensor], g: torch.Generator
) -> torch.Tensor:
    """The pose each sample is trained to fly on: the head's, or the truth with noise, or none.

    A `truth_share` of the in-view samples take the true P_t with horizontal and vertical
    noise of a sigma drawn in [0, pose_noise_m]; an `absent_share` of all samples are told
    "not in view" (NaN), so that the expert has seen both what the head gets wrong and what
    it misses.
    """
    cfg = model.cfg
    b, dev = d["pose"].shape[0], d["pose"].device
    in_view = d["labels"] < ABSENT
    # Drawn on the CPU's generator whatever the device, so the draws are the seed's.
    use_truth = in_view & (torch.rand(b, generator=g) < cfg.truth_share).to(dev)
    sigma = torch.rand(b, 1, generator=g) * cfg.pose_noise_m
    noise = torch.randn(b, 4, generator=g) * sigma
    noise[:, 3] = 0.0  # the yaw of a box's centre is not what is uncertain
    pose = torch.where(use_truth[:, None], d["truth"] + noise.to(dev), d["pose"])
    absent = (torch.rand(b, generator=g) < cfg.absent_share).to(dev)
    return torch.where(absent[:, None], torch.full_like(pose, float("nan")), pose)


def flow_loss(model: TrackingVLA, d: dict[str, torch.Tensor], g: torch.Generator) -> torch.Tensor:
    """The flow-matching MSE of the expert's plan, on augmented estimates and dropped S_t."""
    b = d["plan"].shape[0]
    pose = flight_estimate(model, d, g)
    vector, norm = model.estimate_vector(pose, d["confidence"])
    dev = d["plan"].device
    drop = (torch.rand(b, generator=g) < model.cfg.state_dropout).to(dev)
    hidden, bias = model.encode(d["context"], vector, d["state"], d["instruction"], drop)
    target = model.normalizer.normalize("actions", d["plan"])
    noise = torch.randn(target.shape, generator=g).to(dev)
    t = sample_time(b, g).to(dev)
    x_t, u = flow_pair(target, noise, t)
    return F.mse_loss(model.expert(x_t, t, model.expert.prepare(hidden), bias, norm), u)


def train_tracking(
    cfg: TrackingTrainConfig,
    out: str | Path,
    data: dict[str, np.ndarray],
    progress: bool = True,
    stop_after: int | None = None,
    device: torch.device | None = None,
) -> TrackingVLA:
    """Trains the expert and fusion on `data`, resuming ``out/latest.pt``; returns the model.

    Args:
        cfg: The run (a resumed run must have the same).
        out: The run folder: ``latest.pt`` after every epoch, ``train.log``, ``config.json``.
        data: The arrays of :data:`ARRAYS` (:func:`tracking_rows`, :func:`load_round`).
        progress: Show a progress bar per epoch.
        stop_after: Stop after this many epochs of this call (a run cut short, resumable).
        device: Where to train (default: the CPU); the model comes back on the CPU.

    Raises:
        ValueError: ``out`` holds a run of another configuration.
    """
    torch.manual_seed(cfg.seed)
    dev = device or torch.device("cpu")
    model = TrackingVLA(cfg.model)
    if cfg.init:
        start_from, _ = load_tracking(cfg.init)
        model.load_state_dict(start_from.state_dict())
    else:
        load_head(model, cfg.head)
        in_view = data["labels"] < ABSENT
        stats = {"state": data["state"], "actions": data["plan"]}
        model.normalizer.set_stats(compute_stats(stats | {"target_pose": data["truth"][in_view]}))
    model.to(dev)
    trainable = [p for p in model.parameters() if p.requires_grad]
    n = len(data["labels"])
    steps_per_epoch = n // cfg.batch
    opt = torch.optim.AdamW(trainable, lr=cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.epochs * steps_per_epoch
    )
    parts = {"model": model, "opt": opt, "sched": sched}
    checkpoint = EpochCheckpoint(out, cfg, "tracking", parts)
    start = checkpoint.resume()
    log = checkpoint.log()
    last = cfg.epochs if stop_after is None else min(cfg.epochs, start + stop_after)
    for epoch in range(start, last):
        model.train()
        order = np.random.default_rng([cfg.seed, epoch]).permutation(n)
        g = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
        t0, total = time.time(), 0.0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}", disable=not progress)
        for s in bar:
            i = np.sort(order[s * cfg.batch : (s + 1) * cfg.batch])
            d = {k: torch.from_numpy(np.asarray(data[k][i])).to(dev) for k in ARRAYS}
            d["context"] = d["context"].to(torch.float32)
            loss = flow_loss(model, d, g)
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            total += float(loss.detach())
            bar.set_postfix(loss=f"{total / (s + 1):.4f}")
        line = f"epoch {epoch + 1} flow {total / steps_per_epoch:.4f} {time.time() - t0:.0f}s"
        print(line, file=log, flush=True)
        checkpoint.save(epoch + 1)
    return model.cpu().eval()


def load_tracking(path: str | Path) -> tuple[TrackingVLA, dict[str, Any]]:
    """The model of a tracking run folder (or its ``latest.pt``) and the run's config."""
    p = Path(path)
    ck = torch.load(p / "latest.pt" if p.is_dir() else p, map_location="cpu", weights_only=False)
    model = TrackingVLA(TrackingConfig(**ck["config"]["model"]), pretrained=False)
    model.load_state_dict(ck["model"])
    return model.eval(), ck["config"] | {"epoch": ck["epoch"]}


class TrackingRunner:
    """The model flown from Python: the backbone in onnxruntime, the rest in torch.

    Gives the actions and what the model read of each frame (the arrays of a round), so that
    a flight can be recorded; the export computes the same function in one graph.
    """

    def __init__(self, model: TrackingVLA) -> None:
        from .training import Tokens

        self.model = model.eval()
        self.session = FeatureSession(backbone=model.backbone)
        self.tokens = Tokens(TEXT_TOKENS)

    @torch.inference_mode()
    def __call__(
        self, frames: np.ndarray, state: np.ndarray, texts: Sequence[str], noise: np.ndarray
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Actions ``[B, 25, 4]`` for the current frames, and the head's outputs on them."""
        m = self.model
        coarse, fine = self.session(frames)
        ids, mask = self.tokens(list(texts))
        read = head_outputs(m, coarse, fine, *m.instruction(ids, mask))
        t = {k: torch.from_numpy(v) for k, v in read.items()}
        actions = m.act(
            t["context"].to(torch.float32),
            t["pose"],
            t["confidence"],
            t["instruction"],
            torch.from_numpy(np.asarray(state, np.float32)),
            torch.from_numpy(noise),
        )
        return actions.numpy(), read
