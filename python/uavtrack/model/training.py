"""``uavtrack train CONFIG.toml``: the reference model's training loop.

AdamW with gradient clipping, linear warm-up then cosine decay, an EMA of the weights,
``loss = 2 * L_pos + 0.1 * L_flow``, micro-batches accumulated to the global batch. Every
random draw is a function of the seed and the step (the data order: one permutation per
epoch; noise, flow times and augmentation: a generator seeded per step), so that a
training resumed from a checkpoint (``--resume``) continues exactly as if it had never
stopped. Writes to its folder: ``metrics.csv``, ``curves.png``, ``checkpoints/`` (safetensors
every few minutes and at the end; ``latest.safetensors`` is the newest).
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from ..benchmark.onnx_policy import pad_tokens
from ..errors import InvalidParameterError
from .augment import augment
from .checkpoint import LATEST, load_checkpoint, optimizer_state, save_checkpoint
from .configuration import Config, load_config
from .datasets import (
    ConcatDataset,
    TrainingDataset,
    check_batch,
    dataset_fingerprint,
    open_datasets,
    split,
)
from .modeling import UavTrackVLA, count_parameters, sample_time
from .normalization import compute_stats
from .plotting import plot_curves
from .text import PAD_ID, tokenizer_json

METRICS = (
    "step", "loss", "pos", "flow", "lr", "grad_norm", "ema_decay", "seconds",
    "val_loss", "val_pos", "val_flow",
)  # fmt: skip
STEP_SEED = 1_000_003  # step k's generator is seeded with seed * STEP_SEED + k


def learning_rate(step: int, config: Config) -> float:
    """The learning rate of `step` (0-based): linear warm-up, then cosine to ``min_lr``."""
    t = config.train
    warmup = int(round(t.warmup_fraction * t.steps))
    if step < warmup:
        return t.lr * (step + 1) / warmup
    progress = (step - warmup) / max(1, t.steps - warmup)
    return t.min_lr + 0.5 * (t.lr - t.min_lr) * (1.0 + math.cos(math.pi * min(progress, 1.0)))


def sample_indices(seed: int, rows: int, start: int, count: int) -> np.ndarray:
    """Samples ``start .. start + count`` of the endless stream of per-epoch permutations."""
    out = np.empty(count, dtype=np.int64)
    k = start
    while k < start + count:
        epoch, offset = divmod(k, rows)
        perm = np.random.default_rng([seed, epoch]).permutation(rows)
        take = min(rows - offset, start + count - k)
        out[k - start : k - start + take] = perm[offset : offset + take]
        k += take
    return out


class Ema:
    """An exponential moving average of a model's floating-point state (weights and buffers).

    The decay warms up as ``min(decay, (1 + n) / (10 + n))`` after n updates, so that a
    short run's EMA is not mostly its random initialisation.
    """

    def __init__(self, model: nn.Module, decay: float) -> None:
        self.decay = decay
        self.shadow = {k: v.detach().clone() for k, v in model.state_dict().items()}

    def decay_at(self, updates: int) -> float:
        """The decay used for update number `updates` (0-based)."""
        return min(self.decay, (1.0 + updates) / (10.0 + updates))

    @torch.no_grad()
    def update(self, model: nn.Module, updates: int) -> float:
        """Moves the average towards `model`; returns the decay used."""
        d = self.decay_at(updates)
        for key, value in model.state_dict().items():
            shadow = self.shadow[key]
            if value.dtype.is_floating_point:
                shadow.mul_(d).add_(value.detach(), alpha=1.0 - d)
            else:
                shadow.copy_(value)
        return d


class Tokens:
    """Instructions to padded ids and masks with MiniLM's tokenizer (each text encoded once)."""

    def __init__(self, max_tokens: int) -> None:
        from tokenizers import Tokenizer

        self.tokenizer = Tokenizer.from_str(tokenizer_json(max_tokens))
        self.cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, texts: list[str]) -> tuple[Tensor, Tensor]:
        """``ids`` and ``mask`` int64 ``[B, L]``, padded to the longest text."""
        rows = []
        for text in texts:
            if text not in self.cache:
                enc = self.tokenizer.encode(text)
                self.cache[text] = (np.asarray(enc.ids), np.asarray(enc.attention_mask))
            rows.append(self.cache[text])
        ids, mask = pad_tokens([r[0] for r in rows], [r[1] for r in rows], PAD_ID)
        return torch.from_numpy(ids), torch.from_numpy(mask)


@dataclass
class TrainState:
    """Everything the loop carries between steps."""

    model: UavTrackVLA
    ema: Ema
    optimizer: torch.optim.Optimizer
    params: list[nn.Parameter]
    step: int = 0
    rows: list[dict[str, Any]] = field(default_factory=list)


def build_optimizer(model: nn.Module, config: Config) -> tuple[torch.optim.Optimizer, list]:
    """AdamW over the trainable parameters: weight decay on matrices, none on the rest."""
    t = config.train
    decay: list[nn.Parameter] = []
    plain: list[nn.Parameter] = []
    for p in model.parameters():
        if p.requires_grad:
            (decay if p.ndim >= 2 else plain).append(p)
    groups = [
        {"params": decay, "weight_decay": t.weight_decay},
        {"params": plain, "weight_decay": 0.0},
    ]
    opt = torch.optim.AdamW(groups, lr=t.lr, betas=t.betas, foreach=False)
    return opt, decay + plain


def normalization_stats(dataset: TrainingDataset, config: Config) -> dict:
    """State, label and pose statistics over (up to) ``stats_samples`` rows of the dataset."""
    n = min(len(dataset), config.train.stats_samples)
    idx = np.sort(np.random.default_rng([config.seed, 7]).choice(len(dataset), n, replace=False))
    stacked: dict[str, list[np.ndarray]] = {"state": [], "actions": [], "target_pose": []}
    for start in range(0, n, 256):
        b = dataset.batch(idx[start : start + 256])
        check_batch(b, config.train.label, config.model.aux_head)
        stacked["state"].append(b["state"])
        stacked["actions"].append(b[config.train.label])
        if "target_pose" in b:
            stacked["target_pose"].append(b["target_pose"])
    return compute_stats({k: np.concatenate(v) for k, v in stacked.items() if v})


def to_tensors(raw: dict[str, Any], tokens: Tokens, label: str, g: torch.Generator | None) -> dict:
    """A dataset batch as the tensors :meth:`UavTrackVLA.losses` reads.

    Args:
        raw: ``dataset.batch(indices)``: frames (or cached ``features``), ``state``,
            ``instruction``, the `label` column and, where present, ``target_pose``.
        tokens: The instruction tokenizer.
        label: ``actions`` or ``plan`` (``train.label``), read as ``actions``.
        g: Augment the frames with this generator (None: as they are).
    """
    if "features" in raw:  # train.cache_features: the backbone's, computed once per frame
        visual = {"features": torch.from_numpy(np.ascontiguousarray(raw["features"]))}
    else:
        images = torch.from_numpy(np.ascontiguousarray(raw["images"]))
        visual = {"images": augment(images, g) if g is not None else images}
    ids, mask = tokens(list(raw["instruction"]))
    out = visual | {
        "state": torch.from_numpy(np.asarray(raw["state"], dtype=np.float32)),
        "actions": torch.from_numpy(np.asarray(raw[label], dtype=np.float32)),
        "ids": ids,
        "mask": mask,
    }
    if "target_pose" in raw:
        out["target_pose"] = torch.from_numpy(np.asarray(raw["target_pose"], dtype=np.float32))
    return out


def batch_indices(config: Config, rows: int, online: int, step: int, m: int) -> np.ndarray:
    """Micro-batch `m` of `step`: rows of the endless per-epoch permutations of the dataset.

    With DAgger rows (the last `online` of `rows`) and ``train.dagger_share`` > 0, that share
    of the micro-batch is drawn from them instead (with replacement, seeded by the step).
    """
    t = config.train
    start = step * t.batch_size + m * t.micro_batch
    k = int(round(t.dagger_share * t.micro_batch)) if online else 0
    if k == 0:
        return sample_indices(config.seed, rows, start, t.micro_batch)
    offline = rows - online
    base = sample_indices(config.seed, offline, start, t.micro_batch - k)
    g = np.random.default_rng([config.seed, step, m, 5])
    return np.concatenate([base, offline + g.integers(0, online, size=k)])


def train_step(
    state: TrainState,
    dataset: TrainingDataset,
    tokens: Tokens,
    config: Config,
    online: int = 0,
) -> dict[str, float]:
    """One optimiser step over the global batch (micro-batches accumulated).

    `online` is the number of DAgger rows at the end of `dataset` (:func:`batch_indices`).
    """
    t = config.train
    step = state.step
    lr = learning_rate(step, config)
    for group in state.optimizer.param_groups:
        group["lr"] = lr
    g = torch.Generator().manual_seed(config.seed * STEP_SEED + step)
    torch.manual_seed(config.seed * STEP_SEED + step)  # dropout, if any
    accum = t.batch_size // t.micro_batch
    state.model.train()
    state.optimizer.zero_grad(set_to_none=True)
    sums = {"loss": 0.0, "pos": 0.0, "flow": 0.0}
    for m in range(accum):
        idx = batch_indices(config, len(dataset), online, step, m)
        batch = to_tensors(dataset.batch(idx), tokens, t.label, g if t.augment else None)
        noise = torch.randn(t.micro_batch, *batch["actions"].shape[1:], generator=g)
        flow_t = sample_time(t.micro_batch, g)
        dev = t.device
        batch = {k: v.to(dev) for k, v in batch.items()}
        out = state.model.losses(batch, noise.to(dev), flow_t.to(dev), t.pos_weight, t.flow_weight)
        (out["loss"] / accum).backward()  # type: ignore[no-untyped-call]
        for key in sums:
            if key in out:
                sums[key] += float(out[key].detach()) / accum
    norm = torch.nn.utils.clip_grad_norm_(state.params, t.grad_clip)
    state.optimizer.step()
    decay = state.ema.update(state.model, step)
    state.step += 1
    return sums | {"lr": lr, "grad_norm": float(norm), "ema_decay": decay}


class Validator:
    """Scores the EMA weights on fixed held-out rows, noise and flow times."""

    def __init__(self, val: TrainingDataset, config: Config, tokens: Tokens) -> None:
        from dataclasses import replace

        t = config.train
        n = min(t.val_samples, len(val))
        self.indices = np.linspace(0, len(val) - 1, n).round().astype(np.int64)
        self.val, self.config, self.tokens = val, config, tokens
        cfg = replace(config.model, pretrained_vision=False, pretrained_text=False)
        self.model = UavTrackVLA(cfg).to(t.device)
        g = torch.Generator().manual_seed(config.seed * STEP_SEED - 1)
        self.noise = torch.randn(n, 25, 4, generator=g).to(t.device)
        self.t = sample_time(n, g).to(t.device)

    @torch.no_grad()
    def __call__(self, ema: Ema) -> dict[str, float]:
        """``val_loss``, ``val_pos``, ``val_flow`` (means over the rows)."""
        t = self.config.train
        self.model.load_state_dict(ema.shadow, strict=True)
        self.model.eval()
        sums = {"val_loss": 0.0, "val_pos": 0.0, "val_flow": 0.0}
        n = len(self.indices)
        for start in range(0, n, t.micro_batch):
            part = slice(start, min(n, start + t.micro_batch))
            raw = to_tensors(self.val.batch(self.indices[part]), self.tokens, t.label, None)
            batch = {k: v.to(t.device) for k, v in raw.items()}
            out = self.model.losses(
                batch, self.noise[part], self.t[part], t.pos_weight, t.flow_weight
            )
            w = (part.stop - part.start) / n
            for key in sums:
                if key[4:] in out:
                    sums[key] += w * float(out[key[4:]])
        return sums


def _write_metrics(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=METRICS)
        w.writeheader()
        w.writerows(rows)


def _read_metrics(path: Path, upto: int) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) <= upto]


def _dagger_round(state: TrainState, config: Config, agg: Any) -> None:
    """Flies the EMA model (the one exported) and adds its expert-labelled states to `agg`."""
    from dataclasses import replace

    from .dagger import rollout
    from .policy import TorchPolicy

    t = config.train
    cfg = replace(config.model, pretrained_vision=False, pretrained_text=False)
    learner = UavTrackVLA(cfg)
    learner.load_state_dict({k: v.cpu() for k, v in state.ema.shadow.items()}, strict=True)
    policy = TorchPolicy(learner, config.name)
    seed = config.seed * STEP_SEED + state.step
    agg.add(
        rollout(policy, t.dagger_steps, t.dagger_envs, seed, t.dagger_beta, roads=t.dagger_roads)
    )


def _rounds_before(step: int, every: int) -> int:
    """DAgger rounds run before step `step` starts (one before each step k * every, k >= 1)."""
    return max(step - 1, 0) // every


def _start(config: Config, out: Path, resume: bool, dataset: TrainingDataset) -> TrainState:
    """A fresh training state, or the one of ``out``'s latest checkpoint."""
    if config.train.device == "cuda" and not torch.cuda.is_available():
        raise InvalidParameterError("train.device is 'cuda', but torch sees no CUDA device")
    torch.manual_seed(config.seed)
    model = UavTrackVLA(config.model)
    latest = out / "checkpoints" / LATEST
    if resume and latest.is_file():
        ckpt = load_checkpoint(latest)
        if ckpt.config.to_dict() != config.to_dict():
            raise InvalidParameterError(
                f"{latest} was trained with another config; resume with the same file or "
                "start a new folder"
            )
        model.load_state_dict(ckpt.state("model"), strict=True)
        model.to(config.train.device)
        opt, params = build_optimizer(model, config)
        opt.load_state_dict(optimizer_state(ckpt, opt))
        ema = Ema(model, config.train.ema_decay)
        ema.shadow = {k: v.to(config.train.device) for k, v in ckpt.state("ema").items()}
        rows = _read_metrics(out / "metrics.csv", ckpt.step)
        return TrainState(model, ema, opt, params, ckpt.step, rows)
    if resume:
        print(f"no checkpoint in {out / 'checkpoints'}; starting from step 0")
    init = config.init_path()
    if init is not None:  # a fine-tuning stage: the EMA weights and statistics of another run
        start = load_checkpoint(init)
        if start.config.model != config.model:
            raise InvalidParameterError(
                f"train.init_from {init} holds another architecture; its [model] table must "
                "equal this config's"
            )
        model.load_state_dict(start.state("ema"), strict=True)
        print(f"starting from {start.path} (step {start.step}, EMA weights)")
    else:
        model.normalizer.set_stats(normalization_stats(dataset, config))
    model.to(config.train.device)
    opt, params = build_optimizer(model, config)
    return TrainState(model, Ema(model, config.train.ema_decay), opt, params)


def train(
    config: Config,
    out: str | Path,
    *,
    resume: bool = False,
    dataset: TrainingDataset | None = None,
    stop_after: int | None = None,
    max_minutes: float | None = None,
    progress: bool = True,
) -> TrainState:
    """Trains the model of `config`, writing metrics, curves and checkpoints into `out`.

    Args:
        config: The config (``uavtrack.model.load_config``).
        out: The training folder.
        resume: Continue from ``out``'s latest checkpoint (same config, same data order).
        dataset: Train on this instead of ``config.train.datasets``.
        stop_after: Stop (with a checkpoint) after this many steps in all, as if killed;
            for tests of resuming.
        max_minutes: Stop (with a checkpoint) once this much time has passed; ``--resume``
            continues. The schedule stays that of ``train.steps``.
        progress: Show a progress bar with loss, learning rate and ETA.
    """
    from tqdm import tqdm

    if config.train.threads:
        torch.set_num_threads(config.train.threads)
    folder = Path(out)
    (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
    whole = dataset if dataset is not None else open_datasets(config.dataset_paths())
    fingerprint = dataset_fingerprint(whole)
    base, val = split(whole, config.train.val_fraction)
    state = _start(config, folder, resume, base)
    if config.train.cache_features:
        from .features import CachedFeatures

        cache = config.feature_path() or folder / "features"
        parts = whole.parts if isinstance(whole, ConcatDataset) else [whole]
        encoder = state.model.vision
        whole = ConcatDataset([CachedFeatures(p, encoder, cache, progress) for p in parts])
        base, val = split(whole, config.train.val_fraction)
    data: TrainingDataset = base
    agg = None
    if config.train.dagger:
        from .dagger import AggregatedDataset

        cached = state.model.vision if config.train.cache_features else None
        agg = AggregatedDataset(folder / "dagger", cached)
        agg.load(_rounds_before(state.step, config.train.dagger_every))
        if len(agg):
            data = ConcatDataset([base, agg])
            fingerprint = fingerprint | {"dagger": agg.fingerprint()}
    tokens = Tokens(config.model.max_tokens)
    validate = Validator(val, config, tokens) if val is not None else None
    end = min(config.train.steps, stop_after) if stop_after is not None else config.train.steps
    (folder / "config.toml").write_text(_toml(config))
    params = count_parameters(state.model)
    print(
        f"{config.name}: {params['total']:,} parameters ({params['trainable']:,} trainable), "
        f"{state.model.num_visual_tokens} visual tokens, {len(data):,} samples"
    )
    last_save, t0 = time.monotonic(), time.monotonic()
    offset = float(state.rows[-1]["seconds"]) if state.rows else 0.0  # a resumed run's clock
    bar = tqdm(total=config.train.steps, initial=state.step, disable=not progress, unit="step")
    deadline = t0 + 60 * max_minutes if max_minutes is not None else math.inf
    while state.step < end and time.monotonic() < deadline:
        if agg is not None and state.step and state.step % config.train.dagger_every == 0:
            _dagger_round(state, config, agg)
            data = ConcatDataset([base, agg])
            fingerprint = fingerprint | {"dagger": agg.fingerprint()}
        m = train_step(state, data, tokens, config, len(agg) if agg is not None else 0)
        last = state.step == end or time.monotonic() >= deadline
        if validate is not None and (state.step % config.train.val_every == 0 or last):
            m |= validate(state.ema)
        if state.step % config.train.log_every == 0 or last or "val_loss" in m:
            state.rows.append(
                {"step": state.step, "seconds": round(offset + time.monotonic() - t0, 2)}
                | {k: m[k] for k in METRICS if k in m}
            )
            _write_metrics(folder / "metrics.csv", state.rows)
            bar.set_postfix(loss=f"{m['loss']:.4f}", lr=f"{m['lr']:.2e}")
        bar.update(1)
        if time.monotonic() - last_save > 60 * config.train.checkpoint_minutes:
            _save(state, folder, config, fingerprint)
            last_save = time.monotonic()
    bar.close()
    _save(state, folder, config, fingerprint)
    if state.rows:
        plot_curves(state.rows, folder / "curves.png", title=config.name)
    return state


def _save(state: TrainState, folder: Path, config: Config, fingerprint: dict[str, Any]) -> None:
    ckpts = folder / "checkpoints"
    path = save_checkpoint(
        ckpts / f"step-{state.step:07d}.safetensors",
        config,
        state.step,
        state.model,
        state.ema.shadow,
        state.optimizer,
        fingerprint,
    )
    (ckpts / LATEST).unlink(missing_ok=True)
    (ckpts / LATEST).hardlink_to(path)
    for old in sorted(ckpts.glob("step-*.safetensors"))[: -config.train.keep_checkpoints]:
        old.unlink()


def _toml(config: Config) -> str:
    """The config as TOML text (written beside the run for reference)."""
    lines = [f"name = {_value(config.name)}", f"seed = {config.seed}"]
    for section, table in config.to_dict().items():
        if isinstance(table, dict):
            lines.append(f"\n[{section}]")
            lines += [f"{k} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def cmd_train(args: argparse.Namespace) -> int:
    """``uavtrack train CONFIG.toml [--out DIR] [--resume]``."""
    config = load_config(args.config)
    out = Path(args.out) if args.out else Path("runs") / config.name
    state = train(
        config, out, resume=args.resume, max_minutes=args.max_minutes, progress=not args.no_progress
    )
    print(
        f"trained {config.name} to step {state.step}; checkpoints in {out / 'checkpoints'}; "
        f"export with: uavtrack export {out} --out {config.name}.onnx"
    )
    return 0
