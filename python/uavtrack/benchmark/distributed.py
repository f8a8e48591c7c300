"""Evaluations and collections sharded over a Ray cluster (``pip install 'uavtrack[ray]'``).

The driver (the process that calls :func:`uavtrack.evaluate` or :func:`uavtrack.data.collect`)
keeps everything it does locally: the argument and run-folder checks, the lock, the one writer
of ``episodes.jsonl`` / ``latency.jsonl`` (or of the dataset), resume and the summary. Only the
episodes run elsewhere: one Ray actor per worker slot (``cpus_per_worker`` CPUs each) loads
the policy once, with onnxruntime and the worlds sized to its CPUs, and runs a chunk of
episodes per call with the same loops as a local run (``harness._run_single`` and
``harness._run_batched``), so that per-episode results do not depend on the worker.

The model goes to the workers through Ray's object store (an ONNX file as its bytes, a Python
policy pickled), so that they need no shared file system; they do need uavtrack installed.

Faults: a call whose actor died (:class:`ray.exceptions.RayActorError`, a ``kill -9`` of its
process or its node lost) is queued again and runs on the next free worker (another, or the
same one restarted), at most ``max_retries`` more times per chunk; Ray restarts the actor
(``max_restarts``) and the driver waits for it to answer before it gives it work again. The
driver writes a result only when the call that made it returned, once per key, so a lost
worker neither loses nor duplicates an episode. A policy that raises on a worker is sent back
as the same exception, with the chunk's finished episodes, and stops the run as it does
locally.
"""

from __future__ import annotations

import os
import pickle
import socket
import tempfile
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

from ..checks import THREADS_MAX, check_int
from ..errors import InvalidParameterError, RayUnavailableError, WorkerLostError
from .policy import BuiltinPolicy, Policy
from .suites import Episode

INSTALL = "pip install 'uavtrack[ray]'"
MAX_RETRIES = 3
# A new local cluster, and a connection: no dashboard, and only warnings from Ray itself.
_INIT = {"include_dashboard": False, "logging_level": "warning"}
_ACTIVE: list[RaySession] = []


def active_sessions() -> list[RaySession]:
    """The Ray sessions of this process that are open (for diagnostics and tests)."""
    return list(_ACTIVE)


@dataclass(frozen=True)
class RayConfig:
    """Where and how a run is sharded over Ray.

    Attributes:
        address: None for a new local cluster, ``"auto"`` for the cluster this machine is part
            of (``ray start``), or an address (``"HOST:6379"``, ``"ray://HOST:10001"``).
        num_cpus: CPUs of a new local cluster (default: all cores); ignored with an address.
        cpus_per_worker: CPUs each worker actor reserves (its onnxruntime and world threads).
        chunk: Episodes per actor call (default: twice the batch); results come back per call.
        max_retries: How often a chunk whose worker died runs again before the run stops.
        max_restarts: How often Ray restarts each worker actor.
    """

    address: str | None = None
    num_cpus: int | None = None
    cpus_per_worker: int = 1
    chunk: int | None = None
    max_retries: int = MAX_RETRIES
    max_restarts: int = MAX_RETRIES


def resolve_ray(value: bool | str | RayConfig | None) -> RayConfig | None:
    """``ray=`` of :func:`uavtrack.evaluate` as a checked :class:`RayConfig` (None: local).

    Args:
        value: None or False (no Ray), True or ``"local"`` (a new local cluster), ``"auto"`` or
            an address, or a :class:`RayConfig`.

    Raises:
        InvalidParameterError: a value of another kind or a bad count.
        RayUnavailableError: Ray is not installed.
    """
    if value is None or value is False:
        return None
    if value is True:
        config = RayConfig()
    elif isinstance(value, str) and value.strip():
        address = value.strip()
        config = RayConfig(address=None if address == "local" else address)
    elif isinstance(value, RayConfig):
        config = value
    else:
        raise InvalidParameterError(
            f"invalid ray {value!r}; expected True or 'local' (a new local cluster), 'auto', "
            "an address such as 'HOST:6379', or a uavtrack.benchmark.distributed.RayConfig"
        )
    if config.num_cpus is not None:
        check_int("ray num_cpus", config.num_cpus, 1, THREADS_MAX)
    check_int("ray cpus_per_worker", config.cpus_per_worker, 1, THREADS_MAX)
    if config.chunk is not None:
        check_int("ray chunk", config.chunk, 1, 10**6)
    check_int("ray max_retries", config.max_retries, 0, 1000)
    check_int("ray max_restarts", config.max_restarts, -1, 1000)
    import_ray()
    return config


def import_ray() -> ModuleType:
    """The ``ray`` module.

    Raises:
        RayUnavailableError: Ray is not installed (the message gives the install command).
    """
    try:
        import ray
    except ImportError as e:
        raise RayUnavailableError(
            f"--ray needs Ray, which is not installed here ({e}); install it with: {INSTALL}"
        ) from e
    return ray


# --- the worker side -------------------------------------------------------------------------


@dataclass
class Outcome:
    """What one actor call sends back: its results in order and the error that stopped it.

    Attributes:
        results: The finished items (``(episode, timing)`` pairs, recorded episodes).
        error: The exception that stopped the call (the same type as raised locally), or None.
        trace: The worker's traceback of `error`.
        pid: The worker's process id.
    """

    results: list[Any]
    error: BaseException | None = None
    trace: str = ""
    pid: int = field(default_factory=os.getpid)


def _portable(e: BaseException) -> BaseException:
    """`e` if it survives pickling, else a RuntimeError that names it."""
    try:
        pickle.loads(pickle.dumps(e))
    except Exception:  # noqa: BLE001 - any failure to pickle or rebuild it
        return RuntimeError(f"{type(e).__name__}: {e}")
    return e


def _load(kind: str, name: str, payload: Any, device: str | list[str], threads: int) -> Policy:
    """The policy on a worker from what the driver shipped (see :func:`ship_policy`)."""
    from .onnx_policy import OnnxPolicy

    if kind == "builtin":
        return BuiltinPolicy(name)
    if kind == "onnx":
        # The file's own name, so that the policy's name (the file's stem without metadata)
        # and its messages are the driver's; onnxruntime has the model once loaded.
        with tempfile.TemporaryDirectory(prefix="uavtrack-ray-") as tmp:
            path = Path(tmp) / name
            path.write_bytes(payload)
            return OnnxPolicy(path, device=device, threads=threads)
    policy: Policy = payload
    return policy


class Worker:
    """One worker actor: the policy loaded once, then chunks of episodes per call.

    Args:
        kind: ``"builtin"``, ``"onnx"`` or ``"object"``.
        name: The built-in's name or the ONNX file's name.
        payload: The ONNX file's bytes or the policy object (resolved from the object store).
        device: onnxruntime's device.
        threads: Threads of onnxruntime and of the batched worlds.
        warmup: Leading steps of this worker whose timings are left out of the latency stats.
    """

    def __init__(
        self,
        kind: str,
        name: str,
        payload: Any,
        device: str | list[str],
        threads: int,
        warmup: int,
    ) -> None:
        from .harness import _Warmup

        self.threads = threads
        self.warm = _Warmup(warmup)
        self.policy = _load(kind, name, payload, device, threads) if kind else None

    def pid(self) -> int:
        """This worker's process id (answers while a chunk runs: the actor has two threads)."""
        return os.getpid()

    def evaluate(self, episodes: list[Episode], batch: int) -> Outcome:
        """Runs `episodes` as a local run does; stops at the first error, keeping the rest."""
        from .harness import _run_batched, _run_single

        assert self.policy is not None
        out: list[Any] = []
        try:
            if batch == 1:
                out.extend(_run_single(self.policy, ep, self.warm) for ep in episodes)
            else:
                out.extend(_run_batched(self.policy, episodes, batch, self.warm, self.threads))
        except Exception as e:  # noqa: BLE001 - sent back and raised on the driver
            return Outcome(out, _portable(e), traceback.format_exc())
        return Outcome(out)

    def record(
        self,
        specs: list[dict[str, Any]],
        sources: list[str],
        native: bool,
        shared: tuple[Path, tuple[str, ...], int, list[str]] | None = None,
    ) -> Outcome:
        """Records collection episodes with the built-in expert (:func:`record_episodes`).

        With `shared` (the shared dataset folder, its formats, the first episode's number and
        the episodes' keys), the heavy files are written there (:func:`write_media`) and only
        the small arrays come back.
        """
        from ..data.collect import as_recorded_episode
        from ..data.episode import record_episodes
        from ..data.media import write_media

        try:
            recs = record_episodes(specs, sources, self.threads, native=native)
            if shared is not None:
                root, formats, first, keys = shared
                for k, (r, key, source) in enumerate(zip(recs, keys, sources, strict=True), first):
                    r["key"], r["source"] = key, source
                    r["media"] = write_media(root, as_recorded_episode(k, 0, r), formats)
                    r["frames"] = None
                    r.pop("native_frames", None)
            return Outcome(recs)
        except Exception as e:  # noqa: BLE001 - sent back and raised on the driver
            return Outcome([], _portable(e), traceback.format_exc())


# --- the driver side -------------------------------------------------------------------------


def ship_policy(ray: ModuleType, loaded: Policy) -> tuple[str, str, Any]:
    """``(kind, name, object ref)`` of a policy for the workers, through the object store.

    Raises:
        InvalidParameterError: a Python policy that cannot be pickled.
    """
    from .onnx_policy import OnnxPolicy

    if isinstance(loaded, BuiltinPolicy):
        return "builtin", loaded.name, None
    if isinstance(loaded, OnnxPolicy):
        path = Path(loaded.source)
        return "onnx", path.name, ray.put(path.read_bytes())
    try:
        ref = ray.put(loaded)
    except Exception as e:  # noqa: BLE001 - cloudpickle raises several types
        raise InvalidParameterError(
            f"policy {loaded.name!r} ({type(loaded).__name__}) cannot be pickled to ship it to "
            f"the Ray workers ({type(e).__name__}: {e}); export it to ONNX or make it picklable "
            "(load heavy state lazily in run())"
        ) from e
    return "object", loaded.name, ref


@dataclass
class _Slot:
    actor: Any
    pid: int | None = None


class RaySession:
    """A connection to a Ray cluster for one run (``with RaySession(config) as session``).

    Connects (or starts a local cluster) unless Ray is already initialised in this process,
    and shuts down only what it started.

    Raises:
        InvalidParameterError: the cluster at ``config.address`` cannot be reached.
    """

    def __init__(self, config: RayConfig) -> None:
        self.ray = import_ray()
        self.config = config
        self.started = False
        self.stats: dict[str, Any] = {"workers": 0, "worker_deaths": 0, "retried_chunks": 0}
        self.slots: list[_Slot] = []
        self._t_start = time.perf_counter()
        self._shipped: tuple[str, str, Any] | None = None
        if self.ray.is_initialized():
            self.stats["address"] = "this process's Ray"
            _ACTIVE.append(self)
            return
        try:
            if config.address is None:
                cpus = config.num_cpus or os.cpu_count() or 1
                # "local": a new cluster even where one runs (`ray start`) or RAY_ADDRESS is set.
                self.ray.init(address="local", num_cpus=cpus, **_INIT)
            else:
                _reachable(config.address)
                self.ray.init(address=config.address, **_INIT)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise InvalidParameterError(
                f"cannot connect to the Ray cluster at {config.address!r}: {e}; start one with "
                "`ray start --head` (and `ray start --address=HEAD:6379` on the others), or "
                "give --ray without an address for a local cluster"
            ) from e
        self.started = True
        self.stats["address"] = config.address or "new local cluster"
        _ACTIVE.append(self)

    def __enter__(self) -> RaySession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stops this session's workers, and the cluster if this session started it."""
        self._stop_workers()
        if self in _ACTIVE:
            _ACTIVE.remove(self)
        if self.started:
            self.ray.shutdown()
            self.started = False

    def _stop_workers(self) -> None:
        for slot in self.slots:
            try:
                self.ray.kill(slot.actor, no_restart=True)
            except Exception:  # noqa: BLE001 - already gone
                pass
        self.slots = []

    def ship(self, policy: Policy) -> tuple[str, str, Any]:
        """Puts `policy` into the object store for the workers (see :func:`ship_policy`).

        Raises:
            InvalidParameterError: a Python policy that cannot be pickled.
        """
        self._shipped = ship_policy(self.ray, policy)
        return self._shipped

    def worker_pids(self) -> list[int | None]:
        """The process ids of this session's workers (as last reported)."""
        return [s.pid for s in self.slots]

    def start_workers(
        self, kind: str, name: str, payload: Any, items: int, cpus: int, **kw: Any
    ) -> int:
        """Starts one actor per worker slot of the cluster (at most `items`); returns how many.

        The slots are the cluster's CPUs over ``cpus_per_worker``, busy or not: actors whose
        CPUs are taken (by another job, or by the workers of a run that just ended) start
        when they are free.
        """
        total = float(self.ray.cluster_resources().get("CPU", 0.0))
        n = max(1, min(items, int(total // cpus)))
        remote = self.ray.remote(Worker).options(
            num_cpus=cpus,
            max_restarts=self.config.max_restarts,
            max_task_retries=0,
            max_concurrency=2,
        )
        self._t_start = time.perf_counter()
        self.slots = [_Slot(remote.remote(kind, name, payload, **kw)) for _ in range(n)]
        self.stats["workers"] = n
        self.stats["cpus_per_worker"] = cpus
        return n

    def run(
        self, method: str, items: Sequence[tuple[Any, ...]], describe: Callable[[int], str]
    ) -> Iterator[tuple[int, Outcome]]:
        """Runs ``method(*items[i])`` on the workers; yields ``(i, outcome)`` as calls return.

        Each item runs once on some worker; an item whose worker died runs again (at most
        ``max_retries`` times). The workers answer a probe first, so that a policy that cannot
        load there fails before any episode runs.

        Raises:
            WorkerLostError: an item lost its worker too often, or every worker is gone.
        """
        ray = self.ray
        lost = ray.exceptions.RayActorError
        queue = deque(range(len(items)))
        attempts = [0] * len(items)
        calls: dict[Any, tuple[int, int]] = {}  # ref -> (slot, item)
        probes: dict[Any, int] = {slot.actor.pid.remote(): k for k, slot in enumerate(self.slots)}
        idle: list[int] = []
        dead: list[str] = []
        while queue or calls:
            while idle and queue:
                k, i = idle.pop(), queue.popleft()
                calls[getattr(self.slots[k].actor, method).remote(*items[i])] = (k, i)
            if not calls and not probes:
                raise WorkerLostError(
                    f"every Ray worker is gone ({'; '.join(dead) or 'none started'}) with "
                    f"{len(queue)} chunks left; finished episodes are kept"
                )
            ready, _ = ray.wait([*calls, *probes], num_returns=1)
            ref = ready[0]
            if ref in probes:
                k = probes.pop(ref)
                try:
                    pid = ray.get(ref)
                    idle.append(k)
                    if self.slots[k].pid is None:  # its start-up: process, imports, policy
                        ready = round(time.perf_counter() - self._t_start, 3)
                        self.stats.setdefault("ready_s", []).append(ready)
                    self.slots[k].pid = pid
                except lost as e:
                    dead.append(_first_line(e))
                except ray.exceptions.RayTaskError as e:  # the policy failed to load there
                    raise _cause(e) from None
                continue
            k, i = calls.pop(ref)
            try:
                outcome: Outcome = ray.get(ref)
            except lost as e:
                self.stats["worker_deaths"] += 1
                attempts[i] += 1
                if attempts[i] > self.config.max_retries:
                    raise WorkerLostError(
                        f"{describe(i)} lost its Ray worker {attempts[i]} times (the bound is "
                        f"{self.config.max_retries} retries; last: {_first_line(e)}); finished "
                        "episodes are kept, rerun with --resume"
                    ) from None
                self.stats["retried_chunks"] += 1
                queue.appendleft(i)
                # Ray restarts the actor; it gets work again once it answers.
                probes[self.slots[k].actor.pid.options(max_task_retries=-1).remote()] = k
                continue
            self.slots[k].pid = outcome.pid
            idle.append(k)
            yield i, outcome

    def evaluate_stream(
        self,
        policy: Policy,
        todo: Sequence[Episode],
        *,
        batch: int,
        threads: int,
        warmup: int,
        device: str | list[str],
    ) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
        """The ``(episode, timing)`` pairs of `todo` as the workers finish them, once per key.

        Raises:
            PolicyRuntimeError: the policy raised on a worker (the chunk's finished episodes
                come first).
            WorkerLostError: see :meth:`run`.
        """
        if not todo:
            return
        chunk = self.config.chunk or 2 * batch
        chunks = [list(todo[i : i + chunk]) for i in range(0, len(todo), chunk)]
        kind, name, payload = self._shipped or self.ship(policy)
        # --threads N reserves N CPUs per worker: its onnxruntime and worlds get them.
        per_worker = threads or self.config.cpus_per_worker
        self.start_workers(
            kind,
            name,
            payload,
            len(chunks),
            per_worker,
            device=device,
            threads=per_worker,
            warmup=warmup,
        )
        self.stats |= {"chunk": chunk, "batch": batch}
        written: set[str] = set()
        t0 = time.perf_counter()
        try:
            for _, outcome in self.run("evaluate", [(c, batch) for c in chunks], _keys(chunks)):
                for record, timing in outcome.results:
                    if record["key"] not in written:
                        written.add(record["key"])
                        yield record, timing
                if outcome.error is not None:
                    raise _with_trace(outcome.error, outcome.trace)
        finally:
            self.stats["seconds"] = time.perf_counter() - t0
            self._stop_workers()

    def recorder(
        self, threads: int, shared: tuple[Path, tuple[str, ...]] | None = None
    ) -> tuple[Callable[..., list[dict[str, Any]]], int]:
        """A drop-in for :func:`record_episodes` that records on the workers; and its slots.

        Args:
            threads: CPUs (and recording threads) per worker.
            shared: ``(dataset folder, formats)`` when the workers write the heavy files
                into the folder themselves (``--shared-out``).

        Returns:
            ``(record(specs, sources, native, first, keys), workers)``: records contiguous
            shares of the specs on the workers and returns them in order.
        """
        per_worker = threads or self.config.cpus_per_worker
        n = self.start_workers(
            "", "", None, 10**6, per_worker, device="cpu", threads=per_worker, warmup=0
        )

        def record(
            specs: Sequence[dict[str, Any]],
            sources: Sequence[str],
            native: bool = False,
            first: int = 0,
            keys: Sequence[str] = (),
        ) -> list[dict]:
            size = -(-len(specs) // n)
            parts = [
                (
                    list(specs[i : i + size]),
                    list(sources[i : i + size]),
                    native,
                    None if shared is None else (*shared, first + i, list(keys[i : i + size])),
                )
                for i in range(0, len(specs), size)
            ]
            out: list[list[dict[str, Any]]] = [[] for _ in parts]
            for i, outcome in self.run("record", parts, lambda i: f"recording share {i}"):
                if outcome.error is not None:
                    raise _with_trace(outcome.error, outcome.trace)
                out[i] = outcome.results
            return [r for part in out for r in part]

        return record, n


def _reachable(address: str, timeout: float = 5.0) -> None:
    """Fails fast on a ``HOST:PORT`` nothing listens on (Ray itself retries for minutes).

    Raises:
        ConnectionError: no connection to `address` within `timeout` seconds.
    """
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return  # "auto", "ray://..." and the like: Ray's own checks
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as e:
        raise ConnectionError(f"nothing answers at {address} ({e.strerror or e})") from e


def _keys(chunks: Sequence[Sequence[Episode]]) -> Callable[[int], str]:
    def describe(i: int) -> str:
        keys = [e.key for e in chunks[i]]
        return f"episode{'s' if len(keys) > 1 else ''} {', '.join(keys)}"

    return describe


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _cause(e: Any) -> BaseException:
    """The user's exception inside a RayTaskError (the policy's own error type)."""
    cause = getattr(e, "cause", None)
    return cause if isinstance(cause, BaseException) else e


def _with_trace(error: BaseException, trace: str) -> BaseException:
    """`error` with the worker's traceback as a note (Python 3.11+)."""
    if trace and hasattr(error, "add_note"):
        error.add_note(f"on a Ray worker:\n{trace.rstrip()}")
    return error
