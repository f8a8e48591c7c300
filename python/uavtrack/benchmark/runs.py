"""Run folders on disk: where a run goes, its lock, strict JSON, and reading run files back.

Rules the readers follow (see :mod:`uavtrack.benchmark.results` for the files themselves):

* **Committed lines.** ``episodes.jsonl`` and ``latency.jsonl`` are appended one line at a
  time, each ending in a newline. A final line without its newline is what a kill left
  mid-write: it is not committed, readers skip it and :func:`repair_tail` cuts it before the
  next append. Every other line must be one complete object of its file; a line that is not
  (not UTF-8, not JSON, not an object, an object without its fields) is damage and is refused
  with the file, the line and the way out, because an episode cannot be rebuilt.
* **One timing per episode.** An episode's timings are written before its episode line, the
  commit mark. A kill between the two leaves a latency line whose episode line is missing;
  ``--resume`` runs that episode again and writes a second latency line of the same key.
  The timing that belongs to the committed episode line is therefore the *last* latency line
  of its key: an attempt that committed is never followed by another attempt of its key
  (``--resume`` skips committed keys, the folder's lock keeps a second run out), and an attempt
  whose episode line was lost is always followed by the re-run. :func:`committed_timings`
  keeps exactly that line per committed key.
* **No bare NaN.** Every JSON file of a run folder is written by :func:`dumps`: non-finite
  numbers become ``null`` and ``allow_nan=False`` refuses any that slip through. Readers turn
  a bare ``NaN`` / ``Infinity`` left by an older version into ``null``.
* **Rebuilt, not refused.** ``summary.json`` and ``tables/`` derive from the episode lines; a
  damaged ``summary.json`` is reported as a :class:`~uavtrack.errors.DamagedRunWarning` and
  rebuilt. ``run.json`` (what was evaluated) cannot be rebuilt and is refused.
"""

from __future__ import annotations

import json
import math
import os
import platform
import warnings
from collections.abc import Callable, Iterable, Sequence
from importlib import metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from ..errors import (
    DamagedRunError,
    DamagedRunWarning,
    InvalidParameterError,
    RunFolderError,
    RunLockedError,
    SpecError,
)
from .protocol import resolve_protocol

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: runs go unlocked
    fcntl = None  # type: ignore[assignment]

LOCK = ".lock"

_EPISODE_FIELDS: dict[str, type | tuple[type, ...]] = {
    "key": str,
    "town": str,
    "seed": int,
    "target_type": str,
    "distance": str,
    "instruction": str,
    "steps": int,
    "tracked_steps": int,
    "success": bool,
    "termination": str,
    "collision": bool,
    "invalid_controls": int,
}
_TIMING_FIELDS: dict[str, type | tuple[type, ...]] = {
    "key": str,
    "inference_ns": list,
    "step_ns": list,
    "world_ns": list,
}
_RUN_FIELDS: dict[str, type | tuple[type, ...]] = {"policy": dict, "suite": str, "keys": list}


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float (NaN, Inf) replaced by None, numpy scalars unwrapped."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, **kwargs: Any) -> str:
    """Strict JSON of `value`: non-finite numbers as ``null``, never a bare ``NaN``."""
    return json.dumps(json_safe(value), allow_nan=False, **kwargs)


def write_json(path: Path, value: Any) -> None:
    """Writes `value` as strict JSON to `path` atomically: a kill leaves the old file or the new."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(dumps(value, indent=1))
    os.replace(tmp, path)


def _no_constant(_: str) -> None:
    """Reads a bare NaN / Infinity (older versions wrote them) as null."""
    return None


def _reason(e: OSError) -> str:
    if getattr(e, "errno", None) is not None:
        return e.strerror or str(e)
    return str(e)


def run_folder(out: str | Path, name: str) -> Path:
    """The folder of run `name` under `out`, checked before anything is written.

    Raises:
        RunFolderError: `name` is not a folder name inside `out`, or a file is in the way, or
            the folder cannot be created there (read-only or virtual file system).
    """
    if not isinstance(out, str | os.PathLike) or not isinstance(name, str):
        raise RunFolderError(
            f"invalid out {out!r} or run {name!r}; expected a path and a folder name (a string)"
        )
    base = Path(out)
    given = Path(name)
    if not name or "\x00" in name or given.is_absolute() or ".." in given.parts:
        raise RunFolderError(
            f"invalid --run {name!r}: expected a folder name inside --out {base} (not empty, "
            "not absolute, no '..'); choose another --run name"
        )
    run_dir = base / name
    try:
        inside = run_dir.resolve()
        root = base.resolve()
    except (OSError, RuntimeError) as e:
        raise RunFolderError(f"cannot resolve the run folder {run_dir}: {e}") from e
    if inside == root or root not in inside.parents:
        raise RunFolderError(
            f"--run {name!r} resolves to {inside}, outside --out {root} (a link leads out); "
            "choose another --run name"
        )
    probe = run_dir
    while not probe.exists() and probe != probe.parent:
        if probe.is_symlink():  # a dangling link
            raise RunFolderError(f"{probe} is a link to nothing; choose another --out or --run")
        probe = probe.parent
    if not probe.is_dir():
        what = "the run folder" if probe == run_dir else "--out"
        raise RunFolderError(
            f"{what} {run_dir if probe == run_dir else base}: {probe} is a file, not a folder; "
            "choose another --out or --run name"
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise RunFolderError(
            f"cannot write the run folder {run_dir}: {probe} is not writable (a read-only file "
            "system or no permission); choose another --out"
        )
    return run_dir


class RunLock:
    """The exclusive lock of a run folder, an ``flock`` on its ``.lock`` file.

    Entering creates the folder and takes the lock; the operating system releases it when the
    process ends, however it ends (kill -9 included), so a stale lock file never blocks. The
    file stays (removing it would let two processes lock two different files). Without
    ``fcntl`` (not POSIX) runs are not locked.
    """

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.path = run_dir / LOCK
        self._fd: int | None = None

    def __enter__(self) -> RunLock:
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RunFolderError(
                f"cannot write the run folder {self.run_dir}: {_reason(e)} "
                f"({e.filename or self.run_dir}); choose an --out on a writable file system"
            ) from e
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RunLockedError(
                    f"{self.run_dir} is in use: another uavtrack evaluate holds its lock "
                    f"{self.path}; wait for it to end, or choose another --run name"
                ) from None
            except OSError as e:
                os.close(fd)
                raise RunFolderError(
                    f"cannot lock {self.path}: {_reason(e)} (the file system does not support "
                    "file locks); choose an --out on a local file system"
                ) from e
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            os.close(self._fd)  # releases the flock
            self._fd = None


def _missing(value: Any, fields: dict[str, type | tuple[type, ...]], what: str) -> str | None:
    """What is wrong with `value` as a `what` object, or None."""
    if not isinstance(value, dict):
        return f"{json.dumps(value)[:40]} is a JSON {type(value).__name__}, not {what} object"
    for name, kind in fields.items():
        if name not in value:
            return f'{what} object without its "{name}"'
        v = value[name]
        bad = isinstance(v, bool) and kind is int
        if bad or not isinstance(v, kind):
            return f'{what} object whose "{name}" is {json.dumps(v)[:40]}'
    return None


def repair_tail(path: Path) -> None:
    """Cuts a final line that a killed run left without its newline, so appends stay valid."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


_LINE_WAY_OUT = {
    "episodes.jsonl": (
        "expected one episode object per line, as uavtrack evaluate writes them; delete that "
        "line and pass --resume to run its episode again, or --overwrite to start the run again"
    ),
    "latency.jsonl": (
        "expected one timing object per line, as uavtrack evaluate writes them; delete that "
        "line (its episode then has no timings; --resume after also deleting the episode's "
        "line runs it again), or --overwrite to start the run again"
    ),
}


def read_jsonl(
    path: Path, check: Callable[[Any], str | None] | None = None
) -> list[dict[str, Any]]:
    """The committed lines of a JSON-lines run file (a final line cut by a kill is skipped).

    Args:
        path: The file; a missing file has no lines.
        check: Says what is wrong with a parsed line, or None if it is fine.

    Raises:
        DamagedRunError: a committed line is not UTF-8, not JSON, or fails `check`.
    """
    if not path.exists():
        return []
    way_out = _LINE_WAY_OUT.get(path.name, "expected one JSON object per line")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DamagedRunError(str(path), None, f"cannot be read ({_reason(e)})", way_out) from e
    out = []
    for n, raw in enumerate(data.split(b"\n")[:-1], 1):
        if not raw.strip():
            continue
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as e:
            problem = f"not UTF-8 text (byte {e.start + 1} of the line)"
            raise DamagedRunError(str(path), n, problem, way_out) from e
        try:
            value = json.loads(text, parse_constant=_no_constant)
        except json.JSONDecodeError as e:
            problem = f"not JSON ({e.msg}: column {e.colno})"
            raise DamagedRunError(str(path), n, problem, way_out) from e
        damage = check(value) if check is not None else None
        if damage is not None:
            raise DamagedRunError(str(path), n, damage, way_out)
        out.append(value)
    return out


def read_episodes(path: Path) -> list[dict[str, Any]]:
    """The committed episode lines of ``episodes.jsonl``, each checked for its fields."""
    return read_jsonl(path, lambda v: _missing(v, _EPISODE_FIELDS, "an episode"))


def read_timings(path: Path) -> list[dict[str, Any]]:
    """The committed timing lines of ``latency.jsonl``, each checked for its fields."""
    return read_jsonl(path, lambda v: _missing(v, _TIMING_FIELDS, "a timing"))


def committed_timings(
    timings: Iterable[dict[str, Any]], keys: Sequence[str]
) -> list[dict[str, Any]]:
    """The timing of each committed episode: the last latency line of its key, in `keys` order.

    Latency lines of keys without an episode line (a kill between the two writes) are left
    out; see the module's rules for why the last line of a key is the committed one.
    """
    last = {t["key"]: t for t in timings}
    return [last[k] for k in keys if k in last]


def read_run(path: Path, episodes: int | None = None) -> dict[str, Any]:
    """``run.json``: what was evaluated.

    Args:
        path: The file.
        episodes: The finished episodes beside it, for the message.

    Raises:
        DamagedRunError: the file is empty, cut short, not JSON or lacks its fields (it cannot
            be rebuilt from the episode lines).
    """
    lost = "" if episodes is None else f" (its {episodes} finished episodes are lost)"
    way_out = (
        f"it records what was evaluated and cannot be rebuilt from {path.parent.name}"
        f"/episodes.jsonl; restore it, choose another --run name, or pass --overwrite to "
        f"start the run again{lost}"
    )
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DamagedRunError(str(path), None, f"cannot be read ({_reason(e)})", way_out) from e
    if not data.strip():
        raise DamagedRunError(str(path), None, "empty", way_out)
    try:
        value = json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError as e:
        problem = f"not UTF-8 text (byte {e.start + 1})"
        raise DamagedRunError(str(path), None, problem, way_out) from e
    except json.JSONDecodeError as e:
        problem = f"cut short or not JSON ({e.msg}: line {e.lineno} column {e.colno})"
        raise DamagedRunError(str(path), e.lineno, problem, way_out) from e
    damage = _missing(value, _RUN_FIELDS, "a run")
    if damage is not None:
        raise DamagedRunError(str(path), None, damage, way_out)
    if isinstance(value.get("protocol"), dict):
        # Completed by the core: a run recorded before a reading existed gets the value its
        # episodes were drawn with (procedural roads without "roads"), so that it resumes and
        # is reported beside newer runs of the same protocol.
        try:
            value["protocol"] = resolve_protocol(value["protocol"])
        except (InvalidParameterError, SpecError) as e:
            problem = f"its protocol cannot be read ({e})"
            raise DamagedRunError(str(path), None, problem, way_out) from e
    return value


def read_throughput(path: Path) -> Any:
    """The throughput saved in ``summary.json``; None (with a warning) if the file is damaged."""
    if not path.exists():
        return None
    try:
        value = json.loads(path.read_bytes().decode("utf-8"), parse_constant=_no_constant)
        if not isinstance(value, dict):
            raise ValueError(f"a {type(value).__name__}, not a summary object")
    except (OSError, UnicodeDecodeError, ValueError) as e:
        problem = "is empty" if path.exists() and not path.stat().st_size else f"is damaged ({e})"
        warnings.warn(
            f"{path} {problem}; rebuilt from {path.parent.name}/episodes.jsonl "
            "(the throughput of earlier sessions is lost)",
            DamagedRunWarning,
            stacklevel=3,
        )
        return None
    return value.get("throughput")


# The libraries whose arithmetic a learned policy's closed loop depends on, to the last bit.
_NUMERIC_PACKAGES = ("numpy", "onnxruntime", "uavtrack")


def machine_info() -> dict[str, Any]:
    """What a run was computed on, for ``run.json``.

    A learned policy's episodes reproduce bit for bit only on one CPU and one set of numeric
    libraries (onnxruntime picks its kernels by instruction set), so both are recorded beside
    the core count: a rerun that differs can then be told apart from a bug.

    Returns:
        ``cpus``, ``platform``, ``cpu`` (the model name, or ``None`` where the OS does not
        say) and ``versions`` of the numeric packages installed (``None`` for one missing).
    """
    versions: dict[str, str | None] = {}
    for name in _NUMERIC_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "versions": versions,
    }


def _cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo (Linux), else the platform's word for it."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip() or None
    except OSError:
        pass
    return platform.processor() or None
