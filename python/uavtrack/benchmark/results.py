"""A run's results on disk and in memory: episodes, latency, summary and tables.

A run directory holds

* ``run.json``: what was evaluated (policy, suite, filters, seed, the episode keys);
* ``episodes.jsonl``: one line per finished episode, appended and flushed as it ends;
* ``latency.jsonl``: the per-step timings of each finished episode (written before its
  episode line, so an episode line always has its timings);
* ``summary.json`` and ``tables/`` (Markdown, CSV, LaTeX), rewritten at the end of a run;
* ``.lock``: the folder's lock, held by the ``evaluate`` writing it.

How damaged or partial files are read (and which are rebuilt) is in :mod:`uavtrack.benchmark.runs`.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DamagedRunError, InvalidParameterError, ProtocolMismatchError, SpecError
from .measure_tables import slices_sr_table, slices_table
from .protocol import describe
from .runs import (
    committed_timings,
    dumps,
    read_episodes,
    read_run,
    read_throughput,
    read_timings,
    repair_tail,
)
from .scoring import summarize
from .tables import (
    Table,
    latency_table,
    overall_table,
    prompt_sensitivity_table,
    town_table,
    zero_shot_group_table,
)

EPISODES, LATENCY, RUN, SUMMARY = "episodes.jsonl", "latency.jsonl", "run.json", "summary.json"
_TIMERS = ("inference", "step", "world")


class RunWriter:
    """Appends finished episodes to a run directory, flushing each line as it is written."""

    def __init__(self, run_dir: Path) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        for name in (EPISODES, LATENCY):
            repair_tail(run_dir / name)
        self._episodes = (run_dir / EPISODES).open("a")
        self._latency = (run_dir / LATENCY).open("a")

    def write(self, episode: dict[str, Any], timing: dict[str, Any]) -> None:
        """Writes one episode: its timings first, then its line (the commit mark)."""
        self._latency.write(dumps(timing) + "\n")
        self._latency.flush()
        self._episodes.write(dumps(episode) + "\n")
        self._episodes.flush()

    def close(self) -> None:
        """Closes both files."""
        self._latency.close()
        self._episodes.close()


def _stats(values: np.ndarray) -> dict[str, float]:
    s = values.astype(np.float64) * 1e-9
    return {
        "count": int(s.size),
        "mean_s": float(s.mean()),
        "p50_s": float(np.percentile(s, 50)),
        "p95_s": float(np.percentile(s, 95)),
        "p99_s": float(np.percentile(s, 99)),
        "max_s": float(s.max()),
    }


def latency_summary(timings: Iterable[dict[str, Any]]) -> dict[str, Any] | None:
    """Mean, p50, p95, p99 and max per timer over all steps, warm-up steps excluded."""
    parts: dict[str, list[np.ndarray]] = {t: [] for t in _TIMERS}
    warmup, batch = 0, 1
    for rec in timings:
        skip = int(rec.get("warmup_steps", 0))
        warmup += skip
        batch = max(batch, int(rec.get("batch", 1)))
        for t in _TIMERS:
            parts[t].append(np.asarray(rec[f"{t}_ns"][skip:], dtype=np.int64))
    if not parts["step"]:
        return None
    arrays = {t: np.concatenate(v) for t, v in parts.items()}
    if arrays["step"].size == 0:
        return None
    out: dict[str, Any] = {t: _stats(a) for t, a in arrays.items()}
    out["overhead"] = _stats(arrays["step"] - arrays["inference"])
    out |= {"steps": int(arrays["step"].size), "warmup": warmup, "batch": batch}
    return out


def build_summary(
    run: dict[str, Any], episodes: Sequence[dict[str, Any]], timings: Sequence[dict[str, Any]]
) -> dict[str, Any]:
    """The run's summary: its episodes aggregated by the core, what was run, latency, counts.

    The aggregation is :func:`uavtrack.summarize`'s: SR / ATF with intervals overall, per
    cell, town, town x cell and zero-shot group, prompt sensitivity and the measures.
    """
    summary: dict[str, Any] = {
        "policy": run["policy"],
        "suite": run["suite"],
        "protocol": run.get("protocol"),
        "protocol_label": run.get("protocol_label"),
        "run": run,
    }
    summary |= summarize(episodes)
    summary["latency"] = latency_summary(timings)
    summary["finished"] = len(episodes)
    summary["total"] = len(run["keys"])
    summary["complete"] = len(episodes) == len(run["keys"])
    return summary


def _distinct(runs: Sequence[tuple[str, dict[str, Any]]], key: str) -> list[tuple[str, dict]]:
    """The runs that have `key`, a model shown twice (seen and zero-shot) labelled by suite."""
    sel = [(m, s) for m, s in runs if s.get(key)]
    names = [m for m, _ in sel]
    return [(f"{m} [{s['suite']}]" if names.count(m) > 1 else m, s) for m, s in sel]


def common_protocol(runs: Sequence[tuple[str, dict[str, Any]]]) -> dict[str, Any] | None:
    """The one protocol of the runs that record one (the paper's rows record none).

    Raises:
        ProtocolMismatchError: two runs were scored under different protocols.
    """
    seen: dict[str, tuple[str, dict[str, Any]]] = {}
    for name, s in runs:
        if s.get("protocol") is not None:
            seen.setdefault(json.dumps(s["protocol"], sort_keys=True), (name, s))
    if len(seen) > 1:
        listed = "; ".join(f"{n} under {s.get('protocol_label')}" for n, s in seen.values())
        raise ProtocolMismatchError(
            f"cannot set runs of different protocols side by side ({listed}); report runs of "
            "one protocol at a time"
        )
    return next(iter(seen.values()))[1]["protocol"] if seen else None


def display_names(loaded: Sequence[EvaluationResults]) -> list[str]:
    """The rows' names for runs set side by side.

    Each run is named by its policy, or, where two runs of one suite share a policy name (a
    model before and after retraining, say), by its run folder's name, or by the path as
    given where those are shared too.
    """
    suites = [r.summary["suite"] for r in loaded]
    names = [(suite, r.name) for suite, r in zip(suites, loaded, strict=True)]
    folders = [(suite, r.run_dir.name) for suite, r in zip(suites, loaded, strict=True)]
    out = []
    for r, name, folder in zip(loaded, names, folders, strict=True):
        if names.count(name) == 1:
            out.append(r.name)
        else:
            out.append(r.run_dir.name if folders.count(folder) == 1 else str(r.run_dir))
    return out


def summary_tables(runs: Sequence[tuple[str, dict[str, Any]]]) -> list[Table]:
    """Every table of one or several runs (models side by side, as in the paper).

    Each table notes the protocol that produced it.

    Raises:
        ProtocolMismatchError: the runs were scored under different protocols.
    """
    protocol = common_protocol(runs)
    tables = _tables(runs)
    if protocol is not None:
        line = describe(protocol)
        for t in tables:
            t.note = f"{t.note}\n\n{line}" if t.note else line
    return tables


def _tables(runs: Sequence[tuple[str, dict[str, Any]]]) -> list[Table]:
    label = {"seen": "seen maps", "unseen": "unseen maps", "zero-shot": "zero-shot prompts"}
    tables = []
    for suite in label:
        sel = [(m, s) for m, s in runs if s["suite"] == suite and s.get("by_cell")]
        if sel:
            title = f"Quantitative results on {label[suite]}"
            tables.append(overall_table(sel, f"{suite}_overall", title))
    towns = sorted({t for _, s in runs for t in s.get("by_town_cell", {})})
    for town in towns:
        # Labelled by suite only where a model has two runs on this town (a town belongs to
        # one of seen and unseen, so the paper's seen and unseen rows never clash here).
        on_town = [(m, s) for m, s in runs if town in s.get("by_town_cell", {})]
        tables.append(town_table(_distinct(on_town, "by_town_cell"), town))
    if any(s.get("latency") for _, s in runs):
        tables.append(latency_table(_distinct(runs, "latency")))
    if any(s.get("by_group") for _, s in runs):
        tables.append(zero_shot_group_table(_distinct(runs, "by_group")))
        tables.append(prompt_sensitivity_table(_distinct(runs, "prompt_sensitivity")))
    if any(s.get("measures") for _, s in runs):
        tables.append(slices_table(_distinct(runs, "measures")))
        tables.append(slices_sr_table(_distinct(runs, "by_speed")))
    return tables


@dataclass
class EvaluationResults:
    """The results of one evaluation run.

    Attributes:
        run_dir: Where the run lives on disk.
        run: What was evaluated (``run.json``).
        episodes: One dict per finished episode, in suite order.
        summary: SR / ATF overall and per cell, town and group; latency; throughput.
        timings: Per-step timings of each finished episode (``latency.jsonl``).
    """

    run_dir: Path
    run: dict[str, Any]
    episodes: list[dict[str, Any]]
    summary: dict[str, Any]
    timings: list[dict[str, Any]]

    @property
    def name(self) -> str:
        """The policy's display name."""
        return self.summary["policy"]["name"]

    @property
    def sr(self) -> float:
        """Overall success rate (a fraction)."""
        return float(self.summary["overall"].get("sr", 0.0))

    @property
    def atf(self) -> float:
        """Overall average tracked frames."""
        return float(self.summary["overall"].get("atf", 0.0))

    def tables(self) -> list[Table]:
        """This run's tables."""
        return summary_tables([(self.name, self.summary)])

    def markdown(self, per_town: bool = True) -> str:
        """All tables as one Markdown report (without the per-town ones if not `per_town`)."""
        tables = [t for t in self.tables() if per_town or not t.name.startswith("town_")]
        return "\n\n".join(t.markdown() for t in tables)

    @classmethod
    def load(cls, run_dir: str | Path, *, with_throughput: bool = True) -> EvaluationResults:
        """Reads a run directory (its summary is rebuilt from the episode lines).

        `with_throughput` False skips the throughput saved in ``summary.json`` (the harness,
        which is about to replace it, so that a damaged file is reported once, not twice).

        A damaged ``summary.json`` is rebuilt, with a
        :class:`~uavtrack.errors.DamagedRunWarning`; latency lines count once per committed
        episode (:func:`uavtrack.benchmark.runs.committed_timings`).

        Raises:
            InvalidParameterError: `run_dir` holds no run.
            DamagedRunError: a line of ``episodes.jsonl`` or ``latency.jsonl``, or
                ``run.json``, cannot be read back (the file, the line and the way out named).
        """
        d = Path(run_dir)
        if not (d / RUN).is_file():
            raise InvalidParameterError(
                f"{d} is not a run directory; expected {RUN} and {EPISODES} from uavtrack evaluate"
            )
        lines = read_episodes(d / EPISODES)
        run = read_run(d / RUN, len(lines))
        episodes = order_episodes(run, lines)
        timings = committed_timings(read_timings(d / LATENCY), [e["key"] for e in episodes])
        try:
            summary = build_summary(run, episodes, timings)
        except SpecError as e:
            raise DamagedRunError(
                str(d / EPISODES),
                _bad_line(d / EPISODES),
                f"an episode line the core cannot score ({e})",
                "delete that line and pass --resume to run its episode again, or --overwrite to "
                "start the run again",
            ) from e
        summary["throughput"] = read_throughput(d / SUMMARY) if with_throughput else None
        return cls(d, run, episodes, summary, timings)


def _bad_line(path: Path) -> int | None:
    """The first line of `path` whose episode the core refuses (only looked for on failure)."""
    for n, line in enumerate(path.read_bytes().split(b"\n")[:-1], 1):
        try:
            if line.strip():
                summarize([json.loads(line, parse_constant=lambda _: None)])
        except SpecError:
            return n
    return None


def order_episodes(run: dict[str, Any], episodes: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Episodes in suite order, one per key (the first line of a key wins)."""
    by_key: dict[str, dict[str, Any]] = {}
    for e in episodes:
        by_key.setdefault(e["key"], e)
    return [by_key[k] for k in run["keys"] if k in by_key]
