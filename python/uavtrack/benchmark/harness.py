"""``uavtrack.evaluate``: run a policy over a suite in closed loop and score it.

The tight loop per step: assemble the :class:`~uavtrack.PolicyBatch` with what the policy
asks for (4-frame history, state, instructions, seeded noise, the privileged expert and the
true pose), call ``policy.run``, hand the chunk to the world. The policy call, the world's
step and the whole step are timed apart with ``time.perf_counter_ns``. Latency mode (batch 1)
is the default; with ``batch=N`` N worlds step together and the policy sees one batched call
per step.

Every finished episode is appended and flushed to ``episodes.jsonl`` at once, so a killed run
loses nothing finished and ``resume=True`` runs only what is missing. All arguments and the run
folder are checked before anything is written; the folder's lock keeps a second ``evaluate``
out while one runs (:mod:`uavtrack.benchmark.runs`).
"""

from __future__ import annotations

import functools
import json
import re
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _core
from ..checks import SEED_MAX, THREADS_MAX, check_bool, check_int
from ..errors import (
    InvalidParameterError,
    PolicyRuntimeError,
    ProtocolMismatchError,
    RunExistsError,
)
from .plots import EpisodeVideo, cell_chart, latency_histogram
from .policy import Policy, PolicyBatch, load_policy, policy_info, run_policy
from .protocol import CHUNK_LEN, TICKS_PER_STEP, protocol_label, resolve_protocol
from .results import (
    EPISODES,
    LATENCY,
    RUN,
    SUMMARY,
    EvaluationResults,
    RunWriter,
)
from .runs import RunLock, machine_info, read_episodes, read_run, run_folder, write_json
from .suites import Episode, build_suite

if TYPE_CHECKING:
    from .distributed import RayConfig

DEFAULT_WARMUP = 10
_NOISE_KEY = 0x6E6F697365  # "noise": the episode's noise stream is apart from the world's


def noise_rng(spec_seed: int) -> np.random.Generator:
    """The generator of an episode's flow-matching noise, from its spec seed alone."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([spec_seed, _NOISE_KEY])))


class _Warmup:
    """Counts down the first calls of a process, whose timings are not reported."""

    def __init__(self, steps: int) -> None:
        self.left = max(0, int(steps))

    def take(self) -> bool:
        if self.left:
            self.left -= 1
            return True
        return False


class _Episode:
    """One running episode's bookkeeping: timings, noise, auxiliary-head error."""

    def __init__(self, ep: Episode, policy: Policy, batch: int) -> None:
        self.ep = ep
        self.start = time.perf_counter()
        self.inference: list[int] = []
        self.step: list[int] = []
        self.world: list[int] = []
        self.warmup = 0
        self.batch = batch
        self.pose_error: list[float] = []
        self.noise = noise_rng(int(ep.spec["seed"])) if policy.inputs.noise else None

    def record(self, inference: int, step: int, world: int, warm: bool) -> None:
        self.inference.append(inference)
        self.step.append(step)
        self.world.append(world)
        if warm and len(self.step) == self.warmup + 1:
            self.warmup += 1

    def draw_noise(self) -> np.ndarray:
        if self.noise is None:
            raise TypeError("only a policy that asks for noise has a noise stream")
        return self.noise.standard_normal((CHUNK_LEN, 4), np.float32)

    def finish(self, result: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        ep = self.ep
        record: dict[str, Any] = {
            "key": ep.key,
            "suite": ep.suite,
            "group": ep.group,
            "base_prompt": ep.base_prompt,
        }
        record |= result
        record["wall_s"] = round(time.perf_counter() - self.start, 6)
        if self.pose_error:
            # A NaN / Inf prediction has no error: it is counted, and left out of the mean.
            errors = np.asarray(self.pose_error, dtype=np.float64)
            finite = np.isfinite(errors)
            record["target_pose_mae"] = float(errors[finite].mean()) if finite.any() else None
            record["target_pose_invalid"] = int(errors.size - finite.sum())
        timing = {
            "key": ep.key,
            "batch": self.batch,
            "warmup_steps": self.warmup,
            "inference_ns": self.inference,
            "step_ns": self.step,
            "world_ns": self.world,
        }
        return record, timing


def _run_single(
    policy: Policy,
    ep: Episode,
    warm: _Warmup,
    video_path: Path | None = None,
    outline: bool = True,
) -> tuple[dict, dict]:
    """Latency mode: one world, one policy call per step; a GIF of it to `video_path` if given.

    The GIF outlines the target's box unless `outline` is False.
    """
    video = EpisodeVideo(ep.instruction, outline=outline) if video_path is not None else None
    try:
        return _run_loop(policy, ep, warm, video)
    except PolicyRuntimeError as e:
        raise PolicyRuntimeError(f"{e} (episode {ep.key})") from e
    finally:
        if video is not None and video_path is not None:
            video.save(video_path)


def _film(video: EpisodeVideo | None, world: Any, out: dict[str, Any]) -> None:
    """Adds the camera's current frame to `video` (outside the timed part of the step)."""
    if video is not None:
        images = world.images()
        video.add(images[-1] if images is not None else world.render(), int(out["step"]), out)


def _batch(
    policy: Policy,
    runs: Sequence[_Episode],
    state: np.ndarray,
    steps: np.ndarray,
    images: Callable[[], np.ndarray | None],
    expert: Callable[[str], np.ndarray],
    target_pose: np.ndarray,
) -> PolicyBatch:
    """The policy's inputs for `runs`, with only the optional parts it asks for."""
    wants = policy.inputs
    return PolicyBatch(
        state=state,
        instructions=tuple(r.ep.instruction for r in runs),
        keys=tuple(r.ep.key for r in runs),
        steps=steps,
        images=images() if wants.images else None,
        noise=np.stack([r.draw_noise() for r in runs]) if wants.noise else None,
        expert=expert if wants.privileged else None,
        target_pose=target_pose if wants.privileged else None,
    )


def _record_pose_error(runs: Sequence[_Episode], pose: np.ndarray | None, truth: Any) -> None:
    """The auxiliary head's mean absolute error against the true P_t, per row."""
    if pose is not None:
        err = np.abs(pose - truth).mean(axis=1)
        for r, e in zip(runs, err, strict=True):
            r.pose_error.append(float(e))


def _run_loop(
    policy: Policy, ep: Episode, warm: _Warmup, video: EpisodeVideo | None
) -> tuple[dict, dict]:
    clock = time.perf_counter_ns
    world = _core.World(ep.spec_json(), TICKS_PER_STEP, policy.inputs.images)
    run = _Episode(ep, policy, 1)
    obs = world.observation()
    _film(video, world, obs)

    def frames() -> np.ndarray | None:
        images = world.images()
        return None if images is None else images[None]

    def expert(mode: str) -> np.ndarray:
        return world.expert_action(mode)[None]

    while not world.done:
        t0 = clock()
        step = np.array([obs["step"]], dtype=np.int64)
        truth = obs["target_pose"][None]
        inputs = _batch(policy, [run], obs["state"][None], step, frames, expert, truth)
        t_call = clock()
        actions, pose = run_policy(policy, inputs)
        t1 = clock()
        _record_pose_error([run], pose, truth)
        t_world = clock()
        obs = world.step(actions[0])
        t2 = clock()
        run.record(t1 - t_call, t2 - t0, t2 - t_world, warm.take())
        _film(video, world, obs)
    return run.finish(json.loads(world.result_json()))


def _step_rows(
    policy: Policy,
    vec: Any,
    rows: list[int],
    runs: Sequence[_Episode],
    obs: dict[str, Any],
    actions: np.ndarray,
    warm: _Warmup,
) -> dict[str, Any]:
    """One batched policy call for the running `rows` of `vec`, then one step of all worlds."""
    clock = time.perf_counter_ns
    idx = np.asarray(rows)
    t0 = clock()
    inputs = _batch(
        policy,
        runs,
        obs["state"][idx],
        obs["step"][idx].astype(np.int64),
        lambda: vec.images(rows),
        lambda mode: vec.expert_actions(mode)[idx],
        obs["target_pose"][idx],
    )
    t_call = clock()
    try:
        out, pose = run_policy(policy, inputs)
    except PolicyRuntimeError as e:
        keys = ", ".join(r.ep.key for r in runs)
        raise PolicyRuntimeError(f"{e} (episodes {keys})") from e
    t1 = clock()
    actions[idx] = out
    _record_pose_error(runs, pose, obs["target_pose"][idx])
    t_world = clock()
    stepped: dict[str, Any] = vec.step(actions)
    t2 = clock()
    is_warm = warm.take()
    for r in runs:
        r.record(t1 - t_call, t2 - t0, t2 - t_world, is_warm)
    return stepped


def _run_batched(
    policy: Policy, episodes: Sequence[Episode], batch: int, warm: _Warmup, threads: int
) -> Iterator[tuple[dict, dict]]:
    """Throughput mode: `batch` worlds step together, one batched policy call per step."""
    queue = iter(episodes)
    first = [ep for _, ep in zip(range(batch), queue, strict=False)]
    n = len(first)
    vec = _core.VecWorld(
        [e.spec_json() for e in first], threads, TICKS_PER_STEP, policy.inputs.images
    )
    slots: list[_Episode | None] = [_Episode(e, policy, n) for e in first]
    obs = vec.observation()
    actions = np.zeros((n, CHUNK_LEN, 4), dtype=np.float32)
    while any(s is not None for s in slots):
        done = obs["done"]
        running = [i for i, s in enumerate(slots) if s is not None and not done[i]]
        if running:
            runs = [s for i in running if (s := slots[i]) is not None]
            obs = _step_rows(policy, vec, running, runs, obs, actions, warm)
        done = obs["done"]
        reset = False
        for i, s in enumerate(slots):
            if s is None or not done[i]:
                continue
            yield s.finish(json.loads(vec.result_json(i)))
            nxt = next(queue, None)
            slots[i] = None if nxt is None else _Episode(nxt, policy, n)
            if nxt is not None:
                vec.reset(i, nxt.spec_json())
                reset = True
        if reset:
            obs = vec.observation()


def _video_path(run_dir: Path, ep: Episode) -> Path:
    """Where the GIF of an episode goes."""
    return run_dir / "videos" / (ep.key.replace("/", "_") + ".gif")


def _open_run(run_dir: Path, run: dict[str, Any], resume: bool) -> list[dict[str, Any]]:
    """Checks the run directory; returns the episodes already finished there."""
    if not (run_dir / RUN).exists():
        if (run_dir / EPISODES).exists():
            raise RunExistsError(f"{run_dir} holds {EPISODES} but no {RUN}; use another --run name")
        return []
    lines = read_episodes(run_dir / EPISODES)
    if not resume:
        raise RunExistsError(
            f"{run_dir} already holds a run ({len(lines)} finished episodes); pass --resume to "
            "continue it, --overwrite to replace it, or choose another --run name"
        )
    old = read_run(run_dir / RUN, len(lines))
    if old.get("protocol") != run["protocol"]:
        before = old.get("protocol_label", "an unrecorded protocol (written before protocols)")
        raise ProtocolMismatchError(
            f"cannot resume {run_dir}: it was run under protocol {before}, this evaluation "
            f"asks for {run['protocol_label']}"
            + (" with other readings" if before == run["protocol_label"] else "")
            + "; resume with the same --protocol and options, or choose another --run name"
        )
    for field in ("suite", "keys", "seed", "options"):
        if old.get(field) != run.get(field):
            raise RunExistsError(
                f"cannot resume {run_dir}: its {field} differs from this evaluation's; "
                "resume with the same suite, filters and seed, or choose another --run name"
            )
    before, now = old["policy"], run["policy"]
    if (before["source"], before.get("sha256")) != (now["source"], now.get("sha256")):
        what = "a different model file" if before["source"] == now["source"] else before["source"]
        raise RunExistsError(
            f"cannot resume {run_dir}: it evaluated {what}, not {now['source']} as it is now"
        )
    # Every file read back now, before anything runs: a damaged line stops the resume here.
    return EvaluationResults.load(run_dir).episodes


def evaluate(
    policy: str | Path | Policy,
    suite: str = "seen",
    *,
    towns: Sequence[str] | None = None,
    targets: Sequence[str] | None = None,
    distances: Sequence[str] | None = None,
    episodes_per_cell: int | None = None,
    quick: bool = False,
    seed: int = 0,
    batch: int = 1,
    out: str | Path = "results",
    run: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    device: str | list[str] = "cpu",
    threads: int = 0,
    warmup: int = DEFAULT_WARMUP,
    videos: int = 0,
    outline: bool = True,
    progress: bool = True,
    protocol: str | Mapping[str, Any] | None = None,
    ray: bool | str | RayConfig | None = None,
    **protocol_overrides: Any,
) -> EvaluationResults:
    """Evaluates a policy on a suite; writes the run to ``out/run`` and returns its results.

    Args:
        policy: An ``.onnx`` path (contract v1), a built-in name (``"expert"``, ``"hover"``,
            ``"perturbed"``, ``"wander"``) or a loaded policy.
        suite: ``"seen"``, ``"unseen"`` or ``"zero-shot"``.
        towns: Override the suite's towns.
        targets: Keep only these target types.
        distances: Keep only these distance categories.
        episodes_per_cell: Episodes per (target, distance) cell (per prompt for zero-shot).
        quick: The quick preset (2 per cell, 1 per zero-shot prompt; about a minute).
        seed: Suite seed; the same seed gives the same episodes and scores.
        batch: 1 = latency mode; N > 1 steps N worlds with one batched call per step.
        out: Base directory of runs.
        run: Run name; defaults to ``<policy>-<suite>`` (``-quick`` with the preset).
        resume: Continue an interrupted run, running only the episodes it lacks.
        overwrite: Delete a previous run of the same name first.
        device: ``"cpu"``, ``"cuda"``, ``"tensorrt"`` or explicit onnxruntime providers.
        threads: Threads of the world (batch mode) and of onnxruntime; 0 = all cores.
        warmup: Leading steps of this process whose timings are left out of the latency stats.
        videos: Record the first `videos` episodes run as GIFs in ``videos/`` (latency mode).
        outline: Outline the target's projected box in the videos.
        progress: Show a progress bar with live SR and ATF.
        protocol: ``"default"``, ``"strict"`` or a protocol dict
            (:mod:`uavtrack.benchmark.protocol`); recorded in ``run.json`` and ``summary.json``.
        ray: Shard the episodes over Ray workers (:mod:`uavtrack.benchmark.distributed`): True or
            ``"local"`` for a new local cluster, ``"auto"``, an address, or a ``RayConfig``.
            The run folder, its files and resume are the same as a local run's.
        **protocol_overrides: Readings changed on top of `protocol` (``fov``, ``d_min``,
            ``start``, ``distractors``, ``collisions``, ``state``, ``horizon``, ...).

    Returns:
        The run's :class:`EvaluationResults` (also written to ``summary.json`` and ``tables/``).

    Raises:
        PolicyLoadError, PolicyContractError: the policy cannot be used (nothing is run).
        PolicyRuntimeError: the policy raised; finished episodes stay on disk.
        RunExistsError: the run directory holds another run or `resume` was not given.
        RunFolderError: `out` is a file or not writable, or `run` leaves `out`.
        RunLockedError: another evaluation is writing to the same run folder.
        DamagedRunError: a run file to resume cannot be read back (file and line named).
        InvalidParameterError: a bad suite, filter or count.
        RayUnavailableError: `ray` is given but Ray is not installed.
        WorkerLostError: episodes lost their Ray workers too often; finished ones are kept.
    """
    # Every argument is checked before anything is loaded or written.
    batch = check_int("batch", batch, 1, 4096)
    seed = check_int("seed", seed, 0, SEED_MAX)
    threads = check_int("threads", threads, 0, THREADS_MAX)
    warmup = check_int("warmup", warmup, 0, 10**9)
    videos = check_int("videos", videos, 0, 10**6)
    for flag, value in (("quick", quick), ("resume", resume), ("overwrite", overwrite)):
        check_bool(flag, value)
    if not isinstance(device, str) and not (
        isinstance(device, list) and device and all(isinstance(d, str) for d in device)
    ):
        raise InvalidParameterError(
            f"invalid device {device!r}; expected 'cpu', 'cuda', 'tensorrt' or a list of "
            "onnxruntime provider names"
        )
    if videos and batch > 1:
        raise InvalidParameterError(
            f"invalid videos {videos!r} with batch {batch}; expected a count >= 0, and "
            "videos only in latency mode (batch 1)"
        )
    ray_config = None
    if ray is not None and ray is not False:
        from .distributed import resolve_ray

        ray_config = resolve_ray(ray)
        if videos:
            raise InvalidParameterError(
                f"invalid videos {videos!r} with ray; videos are recorded by local runs only"
            )
    resolved = resolve_protocol(protocol, **protocol_overrides)
    loaded = load_policy(policy, device=device, threads=threads)
    episodes = build_suite(
        suite,
        towns=towns,
        targets=targets,
        distances=distances,
        episodes_per_cell=episodes_per_cell,
        quick=quick,
        seed=seed,
        protocol=resolved,
    )
    default = re.sub(r"[^A-Za-z0-9._-]+", "_", loaded.name) + f"-{suite}" + ("-quick" * quick)
    run_dir = run_folder(out, default if run is None else run)
    config = {
        "policy": policy_info(loaded),
        "suite": suite,
        "seed": seed,
        "protocol": resolved,
        "protocol_label": protocol_label(resolved),
        "options": {
            "towns": sorted({e.spec["town"] for e in episodes}),
            "quick": quick,
            "episodes_per_cell": episodes_per_cell,
        },
        "keys": [e.key for e in episodes],
        "batch": batch,
        "machine": machine_info(),
    }
    with RunLock(run_dir), ExitStack() as stack:
        if overwrite:
            _clear_run(run_dir)
        finished = _open_run(run_dir, config, resume)
        done_keys = {e["key"] for e in finished}
        todo = [e for e in episodes if e.key not in done_keys]
        stream = None
        if ray_config is not None and todo:  # connected once the folder is known to be usable
            from .distributed import RaySession

            session = stack.enter_context(RaySession(ray_config))
            session.ship(loaded)  # a policy that cannot be pickled is refused here
            stream = functools.partial(
                session.evaluate_stream,
                loaded,
                batch=batch,
                threads=threads,
                warmup=warmup,
                device=device,
            )
        write_json(run_dir / RUN, config)
        throughput: dict[str, Any] = {}
        try:
            throughput = _execute(
                loaded,
                todo,
                finished,
                run_dir,
                batch,
                threads,
                warmup,
                videos,
                progress,
                outline,
                stream,
            )
        finally:
            if stream is not None and throughput:
                throughput["ray"] = session.stats
            # Also after a failure or an interrupt: the finished episodes get their tables.
            results = EvaluationResults.load(run_dir, with_throughput=False)
            results.summary["throughput"] = throughput
            write_json(run_dir / SUMMARY, results.summary)
            for table in results.tables():
                table.write(run_dir / "tables")
            title = f"{results.name} on {suite}: SR {100 * results.sr:.1f}%, ATF {results.atf:.1f}"
            cell_chart(results.summary, run_dir / "plots" / "cells.png", title)
            latency_histogram(results.timings, run_dir / "plots" / "latency.png")
    return results


def _clear_run(run_dir: Path) -> None:
    """Removes a previous run's files (only the ones a run writes)."""
    import shutil

    for name in (RUN, EPISODES, LATENCY, SUMMARY):
        (run_dir / name).unlink(missing_ok=True)
    shutil.rmtree(run_dir / "tables", ignore_errors=True)


def _execute(
    policy: Policy,
    todo: Sequence[Episode],
    finished: Sequence[dict[str, Any]],
    run_dir: Path,
    batch: int,
    threads: int,
    warmup: int,
    videos: int,
    progress: bool,
    outline: bool = True,
    remote: Callable[[Sequence[Episode]], Iterator[tuple[dict, dict]]] | None = None,
) -> dict[str, Any]:
    """Runs the missing episodes, appending each as it ends; returns this session's throughput.

    `remote` gives the episodes' results from elsewhere (Ray workers) in place of the local
    loops; they are written, counted and summarised the same way.
    """
    from tqdm import tqdm

    total = len(todo) + len(finished)
    # The bar's SR and ATF are the core's running tally of the same aggregation as the summary.
    tally = _core.Summarizer()
    tally.extend(list(finished))
    count, steps = len(finished), 0
    warm = _Warmup(warmup)
    writer = RunWriter(run_dir)
    start = time.perf_counter()
    stream: Iterator[tuple[dict, dict]] | None = None
    try:
        with tqdm(
            total=total, initial=count, unit="ep", desc=policy.name, disable=not progress
        ) as bar:
            if remote is not None:
                stream = remote(todo)
            elif batch == 1:
                stream = (
                    _run_single(
                        policy, ep, warm, _video_path(run_dir, ep) if k < videos else None, outline
                    )
                    for k, ep in enumerate(todo)
                )
            else:
                stream = _run_batched(policy, todo, batch, warm, threads) if todo else iter(())
            for record, timing in stream:
                writer.write(record, timing)
                count += 1
                steps += record["steps"]
                tally.add(record)
                bar.set_postfix(SR=f"{tally.sr:.2f}", ATF=f"{tally.atf:.0f}")
                bar.update(1)
    finally:
        close = getattr(stream, "close", None)  # a generator: its cleanup runs now
        if close is not None:
            close()
        writer.close()
    wall = time.perf_counter() - start
    ran = count - len(finished)
    return {
        "episodes": ran,
        "steps": steps,
        "seconds": wall,
        "episodes_per_minute": 60.0 * ran / wall if wall > 0 else 0.0,
        "steps_per_second": steps / wall if wall > 0 else 0.0,
        "batch": batch,
    }
