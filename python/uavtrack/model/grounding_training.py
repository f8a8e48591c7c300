"""Training and measuring the dense grounding head on collections (``scripts/grounding.py``).

The backbone is frozen, so its two maps of each frame are computed once (in onnxruntime) and
kept in a feature folder per collection, resumable episode by episode. The head then trains
on them in seeded epochs and checkpoints after each; a killed run resumes at its last epoch.
:func:`frame_metrics` measures a head per frame: how often its top cell is the target's (or a
neighbour), "not in view" when it is not, and the pose error in metres, by the target's size
in the frame and by range, beside the mean predictor.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from ..benchmark.protocol import ACTION_DIM, CHUNK_LEN
from ..data import open_dataset
from .epochs import EpochCheckpoint
from .features import frames_session, run_frames
from .grounding import (
    ABSENT,
    COARSE_CHANNELS,
    FINE_CHANNELS,
    GRID,
    NO_LANGUAGE,
    DenseGroundingHead,
    GroundingBackbone,
    box_cells,
    box_sizes,
    estimate,
    grounding_loss,
    neighbours,
)
from .text import build_text_encoder, tokenizer_json

MAX_TOKENS = 32
FEATURE_BATCH = 64
SIZE_BINS = (0.0, 8.0, 16.0, 1e9)  # px: under 8, 8-16, over 16
RANGE_BINS = (0.0, 6.0, 12.0, 1e9)  # m
ERROR_CAP_M = 999.0  # the pose error of a frame called "not in view" while in view


@dataclass(frozen=True)
class GroundingConfig:
    """A grounding run: its data, head and schedule."""

    train: tuple[str, ...]
    every: int = 2  # rows: every n-th of each episode (neighbours are nearly the same frame)
    width: int = 128
    epochs: int = 8
    batch: int = 64
    lr: float = 2e-3
    pose_weight: float = 0.2
    seed: int = 0
    language: bool = True  # off: the ablation without language (every prompt NO_LANGUAGE)


class Instructions:
    """Every instruction's static MiniLM token vectors, padded: ``[I, L, 384]`` and masks.

    Args:
        language: Off, every text is :data:`~.grounding.NO_LANGUAGE` (the ablation).
    """

    def __init__(self, language: bool = True) -> None:
        from tokenizers import Tokenizer

        self.language = language
        self.tokenizer = Tokenizer.from_str(tokenizer_json(MAX_TOKENS))
        self.table = build_text_encoder("static", MAX_TOKENS, pretrained=True).eval()
        self.index: dict[str, int] = {}
        self._ids: list[list[int]] = []
        self._tensors: tuple[torch.Tensor, torch.Tensor] | None = None

    def ids(self, texts: Sequence[str]) -> np.ndarray:
        """The row of each text in :meth:`tensors` (new texts are added)."""
        out = []
        for t in texts if self.language else [NO_LANGUAGE] * len(texts):
            if t not in self.index:
                self.index[t] = len(self._ids)
                self._ids.append(self.tokenizer.encode(t).ids)
                self._tensors = None
            out.append(self.index[t])
        return np.asarray(out, dtype=np.int64)

    @torch.no_grad()
    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Token vectors ``[I, L, 384]`` and masks ``[I, L]`` of the texts seen so far."""
        if self._tensors is None:  # computed again only when a new text came
            n = max(len(i) for i in self._ids)
            ids = torch.zeros(len(self._ids), n, dtype=torch.int64)
            mask = torch.zeros_like(ids)
            for k, row in enumerate(self._ids):
                ids[k, : len(row)] = torch.tensor(row)
                mask[k, : len(row)] = 1
            self._tensors = (self.table(ids, mask), mask)
        return self._tensors

    def of(self, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """The head's instruction inputs for `rows` (of :meth:`ids`): vectors and masks."""
        tokens, mask = self.tensors()
        t = torch.from_numpy(rows)
        return tokens[t], mask[t]


class FeatureSession:
    """The frozen backbone in onnxruntime: uint8 frames to the coarse and fine maps (float16)."""

    def __init__(
        self, threads: int | None = None, backbone: GroundingBackbone | None = None
    ) -> None:
        module = backbone if backbone is not None else GroundingBackbone()
        self.session = frames_session(module, ["coarse", "fine"], threads)

    def __call__(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[T, 112, 14, 14]`` and ``[T, 40, 28, 28]`` float16 features of ``[T, 224, 224, 3]``."""
        coarse, fine = run_frames(self.session, frames, FEATURE_BATCH)
        return coarse, fine


class GroundingRows:
    """Every `every`-th row of a collection with its features, labels, pose and instruction.

    The features live in ``DATASET/grounding-features/`` (``coarse.npy``, ``fine.npy`` and
    ``done.json``, the episodes computed so far), so a second run and a resumed one reuse them.
    """

    def __init__(
        self,
        path: str | Path,
        every: int,
        instructions: Instructions,
        session: FeatureSession,
        progress: bool = True,
    ) -> None:
        self.path = Path(path)
        reader = open_dataset(self.path)
        cols = reader.columns
        if "target_box" not in cols:
            raise ValueError(f"{path} has no target_box column; collect it again")
        rows = np.concatenate(
            [np.asarray(reader.episode_rows(k))[::every] for k in range(reader.num_episodes)]
        )
        self.rows = rows
        self.episode = cols["episode_index"][rows]
        self.boxes = cols["target_box"][rows]
        self.labels = box_cells(self.boxes)
        self.sizes = box_sizes(self.boxes)
        self.poses = cols["target_pose"][rows].astype(np.float32)
        texts = [reader.tasks[int(t)] for t in cols["task_index"][rows]]
        self.texts = np.asarray(texts)
        self.text_ids = instructions.ids(texts)
        self.coarse, self.fine = self._features(reader, every, session, progress)

    def _features(
        self, reader: Any, every: int, session: FeatureSession, progress: bool
    ) -> tuple[np.ndarray, np.ndarray]:
        folder = self.path / "grounding-features"
        folder.mkdir(exist_ok=True)
        n = len(self.rows)
        shapes = {"coarse": (n, COARSE_CHANNELS, GRID, GRID), "fine": (n, FINE_CHANNELS, 28, 28)}
        done_path = folder / "done.json"
        done = json.loads(done_path.read_text()) if done_path.is_file() else {}
        if done.get("every") != every or done.get("rows") != n:
            done = {"every": every, "rows": n, "episodes": 0}
        mode = "r+" if done["episodes"] else "w+"
        maps = {
            k: np.lib.format.open_memmap(folder / f"{k}.npy", mode, np.float16, s)
            for k, s in shapes.items()
        }
        offset = int(np.searchsorted(self.episode, done["episodes"]))
        todo = range(done["episodes"], reader.num_episodes)
        bar = tqdm(todo, desc=f"features {self.path.name}", disable=not progress, unit="ep")
        for k in bar:
            frames = reader.episode_frames(k)[::every]
            coarse, fine = session(frames)
            maps["coarse"][offset : offset + len(frames)] = coarse
            maps["fine"][offset : offset + len(frames)] = fine
            offset += len(frames)
            if (k + 1) % 20 == 0 or k + 1 == reader.num_episodes:
                for m in maps.values():
                    m.flush()
                done["episodes"] = k + 1
                done_path.write_text(json.dumps(done))
        return maps["coarse"], maps["fine"]

    def __len__(self) -> int:
        return len(self.rows)


class GroundingRound:
    """Rows recorded along flights (``scripts/fly_grounding.py --record``): an on-line round.

    The file holds what :class:`GroundingRows` holds: the backbone's two maps of each frame,
    its label, the true pose, the instruction and the box's size.
    """

    def __init__(self, path: str | Path, instructions: Instructions) -> None:
        self.path = Path(path)
        with np.load(self.path) as z:
            self.coarse, self.fine = z["coarse"], z["fine"]
            self.labels, self.poses, self.sizes = z["labels"], z["poses"], z["sizes"]
            self.texts = z["texts"]
        self.text_ids = instructions.ids([str(t) for t in self.texts])

    def __len__(self) -> int:
        return len(self.labels)


def _concat(parts: Sequence[GroundingRows | GroundingRound]) -> dict[str, np.ndarray]:
    keys = ("labels", "poses", "text_ids", "coarse", "fine")
    return {k: np.concatenate([getattr(p, k) for p in parts]) for k in keys}


def train_head(
    cfg: GroundingConfig,
    out: str | Path,
    instructions: Instructions,
    data: Sequence[GroundingRows | GroundingRound],
    progress: bool = True,
    stop_after: int | None = None,
    device: torch.device | None = None,
) -> DenseGroundingHead:
    """Trains a head on `data`, resuming ``out/latest.pt`` when it is there; returns it.

    Args:
        cfg: The run's configuration (a resumed run must have the same).
        out: The run folder: ``latest.pt`` after every epoch, ``train.log``, ``config.json``.
        instructions: The token vectors of every instruction of `data`.
        data: The training rows.
        progress: Show a progress bar per epoch.
        stop_after: Stop after this many epochs of this call (a run cut short, resumable).
        device: Where to train (default: the CPU); the head comes back on the CPU.

    Raises:
        ValueError: ``out`` holds a run of another configuration.
    """
    torch.manual_seed(cfg.seed)
    dev = device or torch.device("cpu")
    head = DenseGroundingHead(cfg.width).to(dev)
    d = _concat(data)
    n = len(d["labels"])
    steps_per_epoch = n // cfg.batch
    opt = torch.optim.AdamW(head.parameters(), lr=cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.epochs * steps_per_epoch
    )
    checkpoint = EpochCheckpoint(out, cfg, "grounding", {"head": head, "opt": opt, "sched": sched})
    start = checkpoint.resume()
    log = checkpoint.log()
    last = cfg.epochs if stop_after is None else min(cfg.epochs, start + stop_after)
    for epoch in range(start, last):
        head.train()
        order = np.random.default_rng([cfg.seed, epoch]).permutation(n)
        t0, total = time.time(), 0.0
        bar = tqdm(range(steps_per_epoch), desc=f"epoch {epoch + 1}", disable=not progress)
        for s in bar:
            i = np.sort(order[s * cfg.batch : (s + 1) * cfg.batch])
            tokens, mask = instructions.of(d["text_ids"][i])
            scores, poses = head(
                torch.from_numpy(d["coarse"][i]).to(dev),
                torch.from_numpy(d["fine"][i]).to(dev),
                tokens.to(dev),
                mask.to(dev),
            )
            loss = grounding_loss(
                scores,
                poses,
                torch.from_numpy(d["labels"][i]).to(dev),
                torch.from_numpy(d["poses"][i]).to(dev),
                cfg.pose_weight,
            )
            opt.zero_grad()
            loss["loss"].backward()  # type: ignore[no-untyped-call]
            opt.step()
            sched.step()
            total += float(loss["loss"].detach())
            bar.set_postfix(loss=f"{total / (s + 1):.3f}")
        line = f"epoch {epoch + 1} loss {total / steps_per_epoch:.4f} {time.time() - t0:.0f}s"
        print(line, file=log, flush=True)
        checkpoint.save(epoch + 1)
    return head.cpu().eval()


@torch.no_grad()
def predict(
    head: DenseGroundingHead, instructions: Instructions, rows: GroundingRows, batch: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """The head's class ``[N]`` and pose estimate ``[N, 4]`` (NaN where "not in view")."""
    classes, poses = [], []
    for lo in range(0, len(rows), batch):
        scores, per_cell = head(
            torch.from_numpy(rows.coarse[lo : lo + batch]),
            torch.from_numpy(rows.fine[lo : lo + batch]),
            *instructions.of(rows.text_ids[lo : lo + batch]),
        )
        cls, pose = estimate(scores, per_cell)
        classes.append(cls.numpy())
        poses.append(pose.numpy())
    return np.concatenate(classes), np.concatenate(poses)


def other_type_instructions(texts: Sequence[str], seed: int = 0) -> list[str]:
    """For each text, one of `texts` naming the other target type (pedestrian <-> vehicle).

    Flown with these, a head that reads the instruction must move its top cell away from the
    target: the language check of the per-frame figures.
    """
    rng = np.random.default_rng(seed)
    ped = sorted({t for t in texts if "pedestrian" in t})
    veh = sorted({t for t in texts if "pedestrian" not in t})
    if not ped or not veh:
        raise ValueError("the texts name one target type only; no other type to swap in")
    return [str(rng.choice(veh if "pedestrian" in t else ped)) for t in texts]


def frame_metrics(
    labels: np.ndarray,
    classes: np.ndarray,
    truth: np.ndarray,
    estimates: np.ndarray,
    sizes: np.ndarray,
    mean_pose: np.ndarray | None = None,
) -> dict[str, Any]:
    """Per-frame grounding figures where the target is in view, overall and by size and range.

    ``top`` is the share of frames whose winning cell is the target's, ``near`` within one
    cell of it (8-neighbourhood); ``absent`` the share called "not in view" while in view;
    the pose error is the horizontal (x, y) distance in metres, counted as ERROR_CAP_M for a
    frame called "not in view". `mean_pose` gives the mean predictor's median error beside.
    """
    seen = labels < ABSENT
    near = neighbours(classes, labels)
    err = np.hypot(*(estimates[:, :2] - truth[:, :2]).T)
    # A frame called "not in view" (no estimate) counts as an error of ERROR_CAP_M.
    err = np.minimum(np.where(np.isnan(err), ERROR_CAP_M, err), ERROR_CAP_M)
    rng = np.hypot(truth[:, 0], truth[:, 1])

    def part(k: np.ndarray) -> dict[str, Any]:
        k = k & seen
        if not k.any():
            return {"frames": 0}
        e = err[k]
        ahead = estimates[k, 0] - truth[k, 0]
        ahead = ahead[np.isfinite(ahead)]
        return {
            "frames": int(k.sum()),
            "top": float((classes[k] == labels[k]).mean()),
            "near": float(near[k].mean()),
            "absent": float((classes[k] == ABSENT).mean()),
            "pose_err_median_m": float(np.median(e)),
            "pose_err_p90_m": float(np.percentile(e, 90)),
            # Negative: the head puts the target nearer than it is.
            "forward_bias_median_m": float(np.median(ahead)) if ahead.size else None,
        }

    out: dict[str, Any] = {"all": part(seen)}
    if mean_pose is not None:
        base = np.hypot(*(truth[seen, :2] - mean_pose[None, :2]).T)
        out["mean_predictor_err_median_m"] = float(np.median(base))
    if (~seen).any():
        out["absent_recall"] = float((classes[~seen] == ABSENT).mean())
    for name, values, bins in (("size_px", sizes, SIZE_BINS), ("range_m", rng, RANGE_BINS)):
        for lo, hi in zip(bins[:-1], bins[1:], strict=True):
            label = f"{name} {lo:g}-{hi:g}" if hi < 1e8 else f"{name} >{lo:g}"
            out[label] = part((values >= lo) & (values < hi))
    return out


def spell_metrics(labels: np.ndarray, classes: np.ndarray, episodes: np.ndarray) -> dict[str, Any]:
    """How the head's answer holds over time along flights (issue 26, item 6).

    The arrays are ``[steps, worlds]``: the target's cell (ABSENT when not in view), the
    winning class and the episode each world is in at that step. A frame is *wrong* when the
    target is in view and the winning cell is not within one cell of it (a "not in view"
    answer included). A *jump* is a step from a right frame to a wrong one in the same
    episode; a *wrong spell* a run of consecutive wrong frames, which a frame without the
    target in view, a right frame or a new episode ends.

    Returns:
        ``jump_rate`` (jumps per pair of consecutive in-view frames whose first is right),
        ``spells``, the median, 90th percentile and longest spell in steps, and
        ``wrong_in_long_spells`` (the share of wrong frames in spells of 5 steps or more).
    """
    if not (labels.shape == classes.shape == episodes.shape and labels.ndim == 2):
        raise ValueError(
            f"labels, classes and episodes must be [steps, worlds] alike; got "
            f"{labels.shape}, {classes.shape}, {episodes.shape}"
        )
    seen = labels < ABSENT
    wrong = seen & ~neighbours(classes, labels)
    same = episodes[1:] == episodes[:-1]
    pairs = same & seen[1:] & seen[:-1] & ~wrong[:-1]
    jumps = pairs & wrong[1:]
    lengths: list[int] = []
    for w in range(labels.shape[1]):
        run = 0
        for t in range(labels.shape[0]):
            if run and not (wrong[t, w] and same[t - 1, w]):
                lengths.append(run)
                run = 0
            run = run + 1 if wrong[t, w] else 0
        if run:
            lengths.append(run)
    spells = np.asarray(lengths, dtype=np.int64)
    if not spells.size:
        return {"jump_rate": 0.0, "jumps": 0, "spells": 0, "wrong_frames": 0}
    return {
        "jump_rate": float(jumps.sum() / max(int(pairs.sum()), 1)),
        "jumps": int(jumps.sum()),
        "spells": int(spells.size),
        "wrong_frames": int(spells.sum()),
        "spell_median_steps": float(np.median(spells)),
        "spell_p90_steps": float(np.percentile(spells, 90)),
        "spell_longest_steps": int(spells.max()),
        "wrong_in_long_spells": float(spells[spells >= 5].sum() / spells.sum()),
    }


class GroundingPolicy:
    """A trained head as a perception-only :class:`uavtrack.Policy`, for the servo.

    Its actions are a hover; its ``target_pose`` is the head's estimate (NaN when it calls the
    target not in view), which ``ServoPolicy(pose=...)`` flies on.

    Args:
        path: A run folder of :func:`train_head` (its ``latest.pt``) or the checkpoint file.
    """

    def __init__(self, path: str | Path) -> None:
        from ..benchmark.policy import PolicyInputs

        p = Path(path)
        file = p / "latest.pt" if p.is_dir() else p
        ck = torch.load(file, map_location="cpu", weights_only=False)
        self.head = DenseGroundingHead(int(ck["config"]["width"]))
        self.head.load_state_dict(ck["head"])
        self.head.eval()
        self.instructions = Instructions(language=bool(ck["config"].get("language", True)))
        self.session = FeatureSession()
        stem = p.name if p.is_dir() else p.stem
        self.name = stem if stem.startswith("grounding") else f"grounding-{stem}"
        self.source = f"torch:{file}"
        self.inputs = PolicyInputs(images=True)
        self.last_scores = np.zeros((0, ABSENT + 1), np.float32)  # of the latest call
        self.last_pose = np.zeros((0, 4), np.float32)
        self.last_features: tuple[np.ndarray, np.ndarray] | None = None

    @torch.inference_mode()
    def run(self, batch: Any) -> tuple[np.ndarray, np.ndarray]:
        """Zeros ``[B, 25, 4]`` and the pose estimates ``[B, 4]`` of the current frames."""
        coarse, fine = self.session(batch.images[:, -1])
        rows = self.instructions.ids(list(batch.instructions))
        scores, poses = self.head(
            torch.from_numpy(coarse), torch.from_numpy(fine), *self.instructions.of(rows)
        )
        _, pose = estimate(scores, poses)
        self.last_scores, self.last_pose = scores.numpy(), pose.numpy()
        self.last_features = (coarse, fine)
        return np.zeros((len(rows), CHUNK_LEN, ACTION_DIM), np.float32), self.last_pose
