"""SR against perception accuracy: the servo baseline on the true pose with per-step noise.

    python scripts/perception_curve.py [--suites seen,unseen] [--episodes-per-cell 20]
        [--sigmas 0,0.5,1,1.5,2,3,4,6] [--models vla] [--out docs/results/servo]

Evaluates ``servo:noise=SIGMA`` for each SIGMA on each suite, and beside it ``hover``, each
learned model end to end and each as a modular policy (``servo:pose=MODEL``), all on the same
episodes. The runs go to ``results/servo/`` and resume; the curve comes out as
``perception_curve.png``, ``.json`` and ``.md`` in ``--out``. The ladder it shows: hover <
learned model < servo on a model's pose < servo on the true pose < expert.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import uavtrack
from uavtrack.benchmark.plots import perception_curve

RUNS = Path("results/servo")


def _evaluate(policy: str, suite: str, args: argparse.Namespace) -> dict[str, Any]:
    res = uavtrack.evaluate(
        policy,
        suite,
        episodes_per_cell=args.episodes_per_cell,
        batch=8,
        out=RUNS,
        resume=True,
        progress=not args.no_progress,
    )
    s = res.summary["overall"]
    print(f"{suite:7s} {policy:24s} SR {100 * s['sr']:5.1f}% ATF {s['atf']:6.1f}", flush=True)
    return {
        "policy": policy,
        "name": res.summary["policy"]["name"],
        "suite": suite,
        "episodes": s["episodes"],
        "sr": s["sr"],
        "sr_ci": s["sr_ci"],
        "atf": s["atf"],
        "atf_ci": s["atf_ci"],
        "by_target": {
            t: {"sr": g["sr"], "sr_ci": g["sr_ci"], "atf": g["atf"]}
            for t, g in res.summary["by_target"].items()
        },
    }


def _markdown(rows: list[dict[str, Any]]) -> str:
    out = [
        "| suite | policy | episodes | SR (%) | ATF | vehicle SR (%) | pedestrian SR (%) |",
        "|---|---|---:|---|---|---:|---:|",
    ]
    for r in rows:
        lo, hi = (100 * v for v in r["sr_ci"])
        alo, ahi = r["atf_ci"]
        by = r["by_target"]
        out.append(
            f"| {r['suite']} | {r['name']} | {r['episodes']} | {100 * r['sr']:.1f} "
            f"[{lo:.1f}, {hi:.1f}] | {r['atf']:.1f} [{alo:.1f}, {ahi:.1f}] | "
            f"{100 * by['vehicle']['sr']:.1f} | {100 * by['pedestrian']['sr']:.1f} |"
        )
    return "\n".join(out) + "\n"


def main() -> None:
    """Evaluates the curve's policies and writes its PNG, JSON and Markdown."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suites", default="seen,unseen")
    ap.add_argument("--episodes-per-cell", type=int, default=20)
    ap.add_argument("--sigmas", default="0,0.5,1,1.5,2,3,4,6")
    ap.add_argument("--models", default="vla", help="comma list of learned models (or none)")
    ap.add_argument("--out", default="docs/results/servo")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args()
    sigmas = [float(s) for s in args.sigmas.split(",")]
    models = [m for m in args.models.split(",") if m and m != "none"]
    rows: list[dict[str, Any]] = []
    curves: dict[str, list[tuple[float, float, tuple[float, float]]]] = {}
    references: dict[str, float] = {}
    for suite in args.suites.split(","):
        for sigma in sigmas:
            r = _evaluate(f"servo:noise={sigma:g}" if sigma else "servo", suite, args)
            rows.append(r | {"sigma": sigma})
            curves.setdefault(f"{suite}, all", []).append((sigma, r["sr"], tuple(r["sr_ci"])))
            for target, g in r["by_target"].items():
                point = (sigma, g["sr"], tuple(g["sr_ci"]))
                curves.setdefault(f"{suite}, {target}s", []).append(point)
        for policy in ["hover", *models, *(f"servo:pose={m}" for m in models)]:
            r = _evaluate(policy, suite, args)
            rows.append(r)
            references[f"{r['name']}, {suite}"] = r["sr"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perception_curve.json").write_text(json.dumps(rows, indent=1) + "\n")
    (out / "perception_curve.md").write_text(_markdown(rows))
    perception_curve(
        curves,
        references,
        out / "perception_curve.png",
        f"Servo SR against per-step pose noise ({args.episodes_per_cell} episodes per cell, 95%)",
    )
    print(f"wrote {out}/perception_curve.png, .json, .md")


if __name__ == "__main__":
    main()
