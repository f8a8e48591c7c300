"""``uavtrack collect``: expert episodes recorded into a training dataset, resumable.

The collection is a deterministic sequence (see ``recording.rs`` in the core): episode `k`'s
spec depends on (seed, k, towns, protocol) and its source (``expert`` / ``perturbed``) on
(k, mix) alone, so `--frames` and `--episodes` pick a prefix of one sequence, and a resumed
collection equals an uninterrupted one bit for bit. Its seeds hash the suite name
``collect``, which no evaluation suite uses, and its episodes draw the seen vocabulary only.

Pipeline: the core records a batch of episodes on its own thread pool (``--workers``
threads, GIL released) while the previous episodes are encoded and written on a pool of as
many Python threads (PyAV and pyarrow release the GIL); the episodes are committed in order.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import _core
from ..benchmark.protocol import resolve_protocol
from ..benchmark.runs import LOCK, RunLock, write_json
from ..benchmark.specs import SEEN_TOWNS, UNSEEN_TOWNS, resolve_towns
from ..checks import SEED_MAX, THREADS_MAX, check_bool, check_int, check_names
from ..errors import (
    DatasetExistsError,
    DatasetMismatchError,
    DatasetWriteError,
    InternalError,
    InvalidParameterError,
    RunFolderError,
    RunLockedError,
)
from .card import write_card
from .episode import (
    OPTIONAL_SOURCES,
    SOURCES,
    EpisodeWriter,
    RecordedEpisode,
    Staged,
    record_episodes,
)
from .hdf5 import Hdf5Writer
from .lerobot import LeRobotWriter

if TYPE_CHECKING:
    from ..benchmark.distributed import RayConfig

# The formats `--format` accepts; a writer of the EpisodeWriter protocol per name.
WRITERS: dict[str, Callable[[], EpisodeWriter[Any]]] = {
    "lerobot": LeRobotWriter,
    "hdf5": Hdf5Writer,
}
FORMATS: tuple[str, ...] = tuple(WRITERS)
DEFAULT_MIX: dict[str, float] = {"expert": 0.22, "perturbed": 0.78}
COLLECT_META = "meta/uavtrack_collect.json"
EPISODES_MAX = 10_000_000
FRAMES_MAX = 10_000_000_000
# What a resume must agree on (the size may grow).
_IDENTITY = ("seed", "towns", "mix", "formats", "native", "protocol")


def parse_mix(mix: str | Mapping[str, float]) -> dict[str, float]:
    """``"expert=0.22,perturbed=0.78"`` (or a dict) as fractions of the episodes per source.

    Raises:
        InvalidParameterError: an unknown source, a value outside [0, 1], or a sum not 1.
    """
    if isinstance(mix, str):
        out: dict[str, float] = {}
        for part in (p.strip() for p in mix.split(",") if p.strip()):
            name, sep, value = part.partition("=")
            try:
                out[name.strip()] = float(value) if sep else float("nan")
            except ValueError:
                out[name.strip()] = float("nan")
        items = out
    else:
        items = dict(mix)
    bad = [k for k in items if k not in SOURCES]
    values = list(items.values())
    if (
        not items
        or bad
        or not all(isinstance(v, int | float) and 0.0 <= v <= 1.0 for v in values)
        or abs(sum(values) - 1.0) > 1e-6
    ):
        raise InvalidParameterError(
            f"invalid mix {mix!r}; expected source=fraction pairs of {', '.join(SOURCES)} "
            "summing to 1, e.g. expert=0.22,perturbed=0.78"
        )
    # `wander` and `servo` only where asked for: the mix is part of a collection's identity,
    # and those collected before they existed must still resume.
    return {
        s: float(items.get(s, 0.0)) for s in SOURCES if s not in OPTIONAL_SOURCES or items.get(s)
    }


def _takes_turn(k: int, p: Fraction) -> bool:
    """Whether item `k` of a sequence is one of the share `p` spread evenly over it."""
    return ((k + 1) * p).__floor__() > (k * p).__floor__()


def episode_source(k: int, mix: Mapping[str, float]) -> str:
    """Episode `k`'s source, from `k` and the mix alone.

    ``expert`` iff ``floor((k + 1) p) > floor(k p)`` for the expert fraction ``p`` (read as a
    fraction, denominator <= 10**6), so that every prefix of the collection meets the ratio to
    within one episode. The other episodes are ``wander`` by the same rule, with its share of
    them, then ``servo`` likewise among the rest, and otherwise ``perturbed``.
    """
    left = Fraction(1)
    for source in ("expert", *OPTIONAL_SOURCES):
        p = Fraction(mix.get(source, 0.0)).limit_denominator(10**6)
        if p and _takes_turn(k, p / left):
            return source
        # Reached only with p < left (at p = left every episode takes this source's turn).
        k -= ((k + 1) * p / left).__floor__()  # this episode's index among the rest
        left -= p
    return "perturbed"


@dataclass(frozen=True)
class CollectConfig:
    """What a collection is: its identity (what a resume must repeat) and its size.

    Attributes:
        towns: The towns episodes are drawn from, round-robin.
        seed: The collection seed.
        mix: Fraction of episodes per source.
        formats: Dataset formats written (of :data:`FORMATS`).
        native: Also record the native 800x600 frames (into the HDF5 files).
        protocol: The resolved protocol every spec carries.
        episodes: Collect this many episodes (or None).
        frames: Collect episodes until at least this many frames (or None).
    """

    towns: tuple[str, ...]
    seed: int
    mix: dict[str, float]
    formats: tuple[str, ...]
    protocol: dict[str, Any]
    native: bool = False
    episodes: int | None = None
    frames: int | None = None
    command: str = field(default="", compare=False)

    def identity(self) -> dict[str, Any]:
        """The fields a resume must agree on, JSON-compatible."""
        d = asdict(self)
        d["towns"] = list(self.towns)
        d["formats"] = list(self.formats)
        return {k: d[k] for k in _IDENTITY}

    def reached(self, episodes: int, frames: int) -> bool:
        """Whether a collection of `episodes` episodes and `frames` frames is complete."""
        if self.episodes is not None:
            return episodes >= self.episodes
        assert self.frames is not None
        return frames >= self.frames


def make_config(
    *,
    towns: str | Sequence[str] | None = None,
    episodes: int | None = None,
    frames: int | None = None,
    mix: str | Mapping[str, float] | None = None,
    seed: int = 0,
    formats: str | Sequence[str] = ("lerobot",),
    native: bool = False,
    allow_unseen: bool = False,
    protocol: str | Mapping[str, Any] | None = None,
    command: str = "",
    **overrides: Any,
) -> CollectConfig:
    """Checks every argument of a collection (before anything is written).

    Raises:
        InvalidParameterError: a bad count, mix, format or seed; an unseen town without
            `allow_unseen`; both or neither of `episodes` and `frames`; `native` without the
            HDF5 format (only its files hold the native frames).
        UnknownTownError: an unknown town.
    """
    town_list = resolve_towns(
        "seen" if towns is None else (towns if isinstance(towns, str) else list(towns))
    )
    unseen = [t for t in town_list if t in UNSEEN_TOWNS]
    if unseen and not allow_unseen:
        raise InvalidParameterError(
            f"town {', '.join(unseen)} is an unseen (test) town; training data from it would "
            f"leak into the unseen evaluation. Collect from the seen towns "
            f"({', '.join(SEEN_TOWNS)}) or pass --allow-unseen"
        )
    if (episodes is None) == (frames is None):
        raise InvalidParameterError("give exactly one of --episodes N and --frames N")
    if episodes is not None:
        episodes = check_int("episodes", episodes, 1, EPISODES_MAX)
    if frames is not None:
        frames = check_int("frames", frames, 1, FRAMES_MAX)
    fmt = formats.split(",") if isinstance(formats, str) else list(formats)
    fmt_list = check_names("format", [f.strip() for f in fmt if f.strip()], FORMATS)
    if check_bool("native", native) and "hdf5" not in fmt_list:
        raise InvalidParameterError(
            "--native adds the 800x600 frames to the HDF5 files; add hdf5 to --format "
            f"(given: {','.join(fmt_list)})"
        )
    return CollectConfig(
        towns=tuple(dict.fromkeys(town_list)),
        seed=check_int("seed", seed, 0, SEED_MAX),
        mix=parse_mix(DEFAULT_MIX if mix is None else mix),
        formats=tuple(dict.fromkeys(fmt_list)),
        protocol=resolve_protocol(protocol, **overrides),
        native=native,
        episodes=episodes,
        frames=frames,
        command=command,
    )


_SEEN_INSTRUCTIONS: set[str] = set()


def plan_episodes(config: CollectConfig, start: int, count: int) -> list[dict[str, Any]]:
    """Collection episodes ``start .. start + count``: ``{key, spec, source}`` each."""
    if not _SEEN_INSTRUCTIONS:
        _SEEN_INSTRUCTIONS.update(i["instruction"] for i in json.loads(_core.seen_instructions()))
    text = _core.collection_specs(
        list(config.towns), config.seed, start, count, json.dumps(config.protocol)
    )
    out = []
    for k, e in enumerate(json.loads(text), start):
        if e["spec"]["instruction"] not in _SEEN_INSTRUCTIONS:
            raise InternalError(f"collection episode {k} drew an unseen instruction")
        out.append({"key": e["key"], "spec": e["spec"], "source": episode_source(k, config.mix)})
    return out


def replay(spec: Mapping[str, Any], source: str, native: bool = False) -> dict[str, Any]:
    """Records one episode again from its spec and source: the same rows, bit for bit."""
    return record_episodes([dict(spec)], [source], threads=1, native=native)[0]


def _listing(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name != LOCK) if out.is_dir() else []


def _prepare_folder(out: Path, config: CollectConfig, resume: bool, overwrite: bool) -> bool:
    """Checks `out` (the lock held); clears it for `overwrite`. Returns whether it resumes."""
    meta = out / COLLECT_META
    names = _listing(out)
    if not names:
        return False
    if not resume and not overwrite:
        raise DatasetExistsError(
            f"--out {out} is not empty; pass --resume to continue the collection there or "
            "--overwrite to replace it"
        )
    if not meta.exists():
        raise DatasetExistsError(
            f"--out {out} is not empty and holds no uavtrack collection ({COLLECT_META} is "
            "missing); nothing there is removed: choose another --out"
        )
    if overwrite:
        for name in names:
            p = out / name
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        return False
    stored = json.loads(meta.read_text())
    differ = [k for k in _IDENTITY if stored.get(k) != config.identity()[k]]
    if differ:
        details = "; ".join(
            f"{k}: stored {json.dumps(stored.get(k))}, given {json.dumps(config.identity()[k])}"
            for k in differ
        )
        raise DatasetMismatchError(
            f"--resume of {out} with other arguments ({details}); resume with the stored "
            "ones or collect into another --out (--overwrite replaces it)"
        )
    return True


@dataclass
class _Pending:
    episode: RecordedEpisode
    jobs: list[Future[Staged]]

    def done(self) -> bool:
        return all(f.done() for f in self.jobs)


class Collector:
    """One collection into a folder (see :func:`collect`)."""

    def __init__(
        self,
        out: Path,
        config: CollectConfig,
        workers: int,
        progress: bool,
        recorder: Callable[..., list[dict[str, Any]]] | None = None,
        batch: int | None = None,
    ) -> None:
        self.out = out
        self.config = config
        self.workers = workers
        self.progress = progress
        # Where episodes are recorded: the core's pool here, or Ray workers
        # (uavtrack.benchmark.distributed).
        self.recorder = recorder
        self.batch = 2 * workers if batch is None else batch
        self.writers: list[EpisodeWriter[Any]] = [WRITERS[f]() for f in config.formats]
        self.episodes: list[dict[str, Any]] = []  # committed summaries (with "length")
        self.frames = 0

    def open(self, resume: bool) -> None:
        """Writes the collection's arguments; opens the writers at the committed count."""
        (self.out / "meta").mkdir(parents=True, exist_ok=True)
        committed = min((w.committed(self.out) for w in self.writers), default=0) if resume else 0
        summaries: list[list[dict[str, Any]]] = []
        for w in self.writers:
            summaries.append(w.open(self.out, committed))
        self.episodes = summaries[0] if summaries else []
        self.frames = sum(int(e["length"]) for e in self.episodes)
        meta = {
            **self.config.identity(),
            "episodes": self.config.episodes,
            "frames": self.config.frames,
            "command": self.config.command,
            "package_version": _core.__version__,
        }
        write_json(self.out / COLLECT_META, meta)

    def run(self) -> dict[str, Any]:
        """Records, writes and commits episodes until the requested size; returns a summary."""
        from tqdm import tqdm

        batch = self.batch
        start_frames, t0 = self.frames, time.perf_counter()
        recorder = ThreadPoolExecutor(1, thread_name_prefix="uavtrack-record")
        pool = ThreadPoolExecutor(self.workers, thread_name_prefix="uavtrack-write")
        pending: deque[_Pending] = deque()
        planned = len(self.episodes)
        bar = tqdm(
            total=self._estimate(),
            initial=self.frames,
            unit="frame",
            unit_scale=True,
            desc="collect",
            disable=not self.progress,
            smoothing=0.1,
        )
        failed = False
        try:
            rec: Future[list[dict[str, Any]]] | None = None
            queued_frames = self.frames
            if not self.config.reached(planned, queued_frames):
                rec = recorder.submit(self._record, planned, batch)
            while rec is not None:
                recs = rec.result()
                kept = []
                for r in recs:
                    if self.config.reached(planned, queued_frames):
                        break
                    kept.append((planned, queued_frames, r))
                    planned += 1
                    queued_frames += int(r["tracked"].shape[0])
                rec = None
                if not self.config.reached(planned, queued_frames):
                    rec = recorder.submit(self._record, planned, batch)
                for k, offset, r in kept:
                    ep = as_recorded_episode(k, offset, r)
                    jobs = [pool.submit(w.stage(ep)) for w in self.writers]
                    pending.append(_Pending(ep, jobs))
                    while pending and (len(pending) > batch or pending[0].done()):
                        self._commit(pending.popleft(), bar)
            while pending:
                self._commit(pending.popleft(), bar)
        except BaseException as e:
            failed = True
            for p in pending:
                for w, f in zip(self.writers, p.jobs, strict=True):
                    try:
                        w.discard(f.result())
                    except BaseException:  # noqa: BLE001 - the job failed: nothing staged
                        pass
            pending.clear()
            if isinstance(e, OSError):
                raise self._write_error(e) from e
            raise
        finally:
            bar.close()
            recorder.shutdown(wait=True, cancel_futures=True)
            pool.shutdown(wait=True, cancel_futures=True)
            for w in self.writers:
                w.close()
            if failed:
                try:  # the card of what is committed, if the disk lets it be written
                    write_card(self.out, self.config, self.episodes)
                except OSError:
                    pass
        write_card(self.out, self.config, self.episodes)
        elapsed = time.perf_counter() - t0
        new = self.frames - start_frames
        return {
            "out": str(self.out),
            "episodes": len(self.episodes),
            "frames": self.frames,
            "new_frames": new,
            "seconds": elapsed,
            "frames_per_s": new / elapsed if elapsed > 0 else 0.0,
        }

    def _estimate(self) -> int:
        if self.config.frames is not None:
            return self.config.frames
        assert self.config.episodes is not None
        left = max(0, self.config.episodes - len(self.episodes))
        mean = (
            self.frames / len(self.episodes) if self.episodes else self.config.protocol["horizon"]
        )
        return int(self.frames + left * mean)

    def _record(self, start: int, count: int) -> list[dict[str, Any]]:
        planned = plan_episodes(self.config, start, count)
        specs, sources = [p["spec"] for p in planned], [p["source"] for p in planned]
        keys = [p["key"] for p in planned]
        native = self.config.native
        if self.recorder is not None:
            recs = self.recorder(specs, sources, native=native, first=start, keys=keys)
        else:
            recs = record_episodes(specs, sources, self.workers, native=native)
        for p, r in zip(planned, recs, strict=True):
            r["key"], r["source"] = p["key"], p["source"]
        return recs

    def _commit(self, p: _Pending, bar: Any) -> None:
        staged = [f.result() for f in p.jobs]
        for w, s in zip(self.writers, staged, strict=True):
            w.commit(s)
        ep = p.episode
        self.episodes.append({"length": ep.length, **ep.summary()})
        self.frames += ep.length
        bar.update(ep.length)
        bar.total = max(self._estimate(), self.frames)
        bar.set_postfix(episodes=len(self.episodes))

    def _write_error(self, e: OSError) -> DatasetWriteError:
        what = "no space left on the device" if e.errno == errno.ENOSPC else (e.strerror or str(e))
        return DatasetWriteError(
            f"cannot write the dataset {self.out}: {what} ({e.filename or self.out}); the "
            f"episode being written was removed, {len(self.episodes)} episodes are committed. "
            "Free space (or fix the folder) and rerun with --resume"
        )


def as_recorded_episode(k: int, offset: int, r: dict[str, Any]) -> RecordedEpisode:
    """Collection episode `k` (its first row at global index `offset`) from a recording."""
    return RecordedEpisode(
        episode_index=k,
        frame_offset=offset,
        key=r["key"],
        source=r["source"],
        spec=r["spec"],
        result=r["result"],
        frames=r.get("frames"),
        state=r["state"],
        action=r["action"],
        plan=r["plan"],
        target_pose=r["target_pose"],
        target_box=r["target_box"],
        uav_pose=r["uav_pose"],
        tracked=r["tracked"],
        native_frames=r.get("native_frames"),
        media=r.get("media"),
    )


def collect(
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    overwrite: bool = False,
    workers: int | None = None,
    progress: bool = False,
    ray: bool | str | RayConfig | None = None,
    shared_out: bool = False,
    **kwargs: Any,
) -> dict[str, Any]:
    """Collects expert episodes into a dataset folder (LeRobot v2.1; see docs/DATASETS.md).

    Args:
        out: The dataset folder (created; must be empty unless `resume` or `overwrite`).
        resume: Continue the collection in `out` to the requested size.
        overwrite: Replace the collection in `out`.
        workers: Threads for recording and for encoding (default: all cores).
        progress: Show a progress bar (frames/s, ETA).
        ray: Record the episodes on Ray workers (as ``uavtrack.evaluate``'s `ray`); the
            driver writes the files, so the dataset is the same bit for bit.
        shared_out: With `ray`: `out` is a path every node sees, and the workers write the
            episodes' videos and HDF5 files there themselves (:mod:`uavtrack.data.media`);
            the driver writes the parquet and the metadata and commits in order, so the
            dataset is still the same bit for bit, with the encoding spread over the workers.
        **kwargs: The collection's arguments (:func:`make_config`): ``towns``, ``episodes`` or
            ``frames``, ``mix``, ``seed``, ``formats``, ``allow_unseen``, ``protocol``,
            protocol overrides (``horizon``...), ``command``.

    Returns:
        ``{out, episodes, frames, new_frames, seconds, frames_per_s}``.

    Raises:
        InvalidParameterError: a bad argument (nothing is written); `shared_out` without `ray`.
        DatasetExistsError: `out` is not empty and neither `resume` nor `overwrite` is given.
        DatasetMismatchError: `resume` with other arguments than the stored ones.
        RunFolderError: `out` cannot be created or written, or another collection holds it.
        DatasetWriteError: a file could not be written (the partial episode is removed).
        RayUnavailableError: `ray` is given but Ray is not installed.
    """
    config = make_config(**kwargs)
    ray_config = None
    if ray is not None and ray is not False:
        from ..benchmark.distributed import resolve_ray

        ray_config = resolve_ray(ray)
    if check_bool("shared_out", shared_out) and ray_config is None:
        raise InvalidParameterError(
            "--shared-out lets Ray workers write into --out; give --ray as well"
        )
    if resume and overwrite:
        raise InvalidParameterError("give --resume or --overwrite, not both")
    n_workers = (os.cpu_count() or 1) if workers is None else workers
    n_workers = check_int("workers", n_workers, 1, THREADS_MAX)
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise RunFolderError(f"--out {root} is a file, not a folder; choose another --out")
    try:
        lock = RunLock(root).__enter__()
    except RunLockedError:
        raise RunLockedError(
            f"{root} is in use: another uavtrack collect holds its lock {root / LOCK}; wait for "
            "it to end or choose another --out"
        ) from None
    try:
        resuming = _prepare_folder(root, config, resume, overwrite)
        if ray_config is not None:
            from ..benchmark.distributed import RaySession

            with RaySession(ray_config) as session:
                shared = (root.resolve(), config.formats) if shared_out else None
                record, slots = session.recorder(ray_config.cpus_per_worker, shared)
                batch = 2 * slots * ray_config.cpus_per_worker
                collector = Collector(root, config, n_workers, progress, record, batch)
                return _run(collector, resuming)
        return _run(Collector(root, config, n_workers, progress), resuming)
    finally:
        lock.__exit__(None, None, None)


def _run(collector: Collector, resuming: bool) -> dict[str, Any]:
    try:
        collector.open(resuming)
    except OSError as e:
        raise collector._write_error(e) from e
    return collector.run()
