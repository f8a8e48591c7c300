"""Reference-model latency: batch-1 step inference, onnxruntime against torch eager.

For a few input sizes, token stages and text encoders, builds the reference model (the
pretrained weights; latency does not depend on training), exports it under contract v1 and
times one policy call at batch 1 (4 frames, state, a real instruction, noise; 10 Euler
steps) in onnxruntime and in torch eager, in alternating blocks so that both see the same
machine load (not call by call: onnxruntime's spinning worker threads and torch's would fight
over the two cores). Writes the table into BENCHMARKS.md (needs ``uavtrack[train]``).

    python benchmarks/model_bench.py [--threads 2] [--iters 200] [--variants default,static]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sections import write_section  # noqa: E402

# name -> ModelConfig fields that differ from the defaults (configs/vla.toml)
LIGHT = {"fusion_layers": 3, "action_hidden": 128, "action_layers": 2}
VARIANTS: dict[str, dict[str, Any]] = {
    "wide": {"fusion_layers": 4, "action_hidden": 256, "action_layers": 3},
    "light": LIGHT,
    "light-static": LIGHT | {"text_encoder": "static"},
    "light-head": LIGHT | {"vision_stage": "head"},
    "light-224-stride32": LIGHT | {"image_size": 224, "vision_stage": "stride32"},
    # configs/vla-224.toml: the reference model at the 224-pixel input
    "light-static-224": LIGHT
    | {"text_encoder": "static", "image_size": 224, "vision_stage": "stride32"},
}
PROMPT = "Track the adult female pedestrian at a long distance."


def _quantiles(times: list[float]) -> dict[str, float]:
    ms = 1e3 * np.asarray(times)
    return {q: float(np.percentile(ms, p)) for q, p in (("p50", 50), ("p95", 95), ("p99", 99))}


def _breakdown(m: Any, tensors: list, iters: int) -> dict[str, float]:
    """The p50 (ms) in torch eager of the parts: vision, text, the encoder, 10 Euler steps."""
    import torch

    images, state, ids, mask, noise = tensors
    with torch.inference_mode():
        hidden, bias = m.encode(m.vision(images), state, ids, mask)
        calls = {
            "vision": lambda: m.vision(images),
            "text": (lambda: m.text(ids, mask)) if m.text is not None else None,
            "encode": lambda: m.encode(m.vision(images), state, ids, mask),
            "sample": lambda: m.sample(hidden, bias, noise),
        }
        out = {}
        for part, call in calls.items():
            if call is None:
                continue
            times = []
            for i in range(iters + 3):
                t0 = time.perf_counter()
                call()
                if i >= 3:
                    times.append(time.perf_counter() - t0)
            out[part] = _quantiles(times)["p50"]
    return out


def _feed(path: Path) -> dict[str, np.ndarray]:
    """Batch-1 inputs of an export: random frames, state and noise (seed 0), :data:`PROMPT`."""
    from uavtrack import OnnxPolicy

    ids, mask = (a[None] for a in OnnxPolicy(path).tokenize(PROMPT))
    g = np.random.default_rng(0)
    images = g.integers(0, 256, (1, 4, 224, 224, 3), dtype=np.uint8)
    state = g.normal(size=(1, 4)).astype(np.float32)
    noise = g.normal(size=(1, 25, 4)).astype(np.float32)
    return {"images": images, "state": state, "instruction_ids": ids,
            "instruction_mask": mask, "noise": noise}  # fmt: skip


def measure(name: str, threads: int, iters: int, tmp: Path) -> dict:
    """Exports one variant and times it in onnxruntime and torch, in alternating blocks."""
    import onnxruntime as ort
    import torch

    from uavtrack.model import Config, ModelConfig
    from uavtrack.model.export import export_model
    from uavtrack.model.modeling import UavTrackVLA, count_parameters

    cfg = replace(ModelConfig(), **VARIANTS[name])
    torch.manual_seed(0)
    model = UavTrackVLA(cfg).eval()
    path = tmp / f"{name}.onnx"
    export_model(model, path, Config(name=f"bench-{name}", model=cfg))
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    feed = _feed(path)
    feed["images"][:, 0] = 0
    tensors = [torch.from_numpy(feed[k]) for k in feed]
    torch.set_num_threads(threads)
    ort_t, torch_t = [], []
    # block by block (onnxruntime's spinning threads and torch's would fight call by call)
    with torch.inference_mode():
        for _block in range(2):
            for i in range(iters // 2 + 5):
                t0 = time.perf_counter()
                session.run(None, feed)
                if i >= 5:
                    ort_t.append(time.perf_counter() - t0)
            for i in range(iters // 2 + 5):
                t0 = time.perf_counter()
                model(*tensors)
                if i >= 5:
                    torch_t.append(time.perf_counter() - t0)
    parts = _breakdown(model, tensors, iters // 2)
    params = count_parameters(model)
    return {
        "parts": parts,
        "name": name, "size": cfg.image_size, "stage": cfg.vision_stage, "text": cfg.text_encoder,
        "fusion": cfg.fusion_layers, "expert": f"{cfg.action_hidden} x {cfg.action_layers}",
        "tokens": model.num_visual_tokens, "params": params["total"],
        "mib": path.stat().st_size / 2**20, "ort": _quantiles(ort_t), "torch": _quantiles(torch_t),
    }  # fmt: skip


def train_steps(threads: int, iters: int) -> dict[str, list[float]]:
    """Seconds per optimiser step (batch 64, forward, backward, AdamW) of the reference model.

    From the frames (the frozen backbone in every step) against the cached features of
    ``train.cache_features``, alternating step by step; reading the frames is not included.
    """
    import torch

    from uavtrack.model import load_config
    from uavtrack.model.datasets import SyntheticDataset
    from uavtrack.model.modeling import UavTrackVLA, sample_time
    from uavtrack.model.training import Tokens, build_optimizer

    config = load_config(Path(__file__).resolve().parent.parent / "configs" / "vla.toml")
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = UavTrackVLA(config.model).train()
    opt, _ = build_optimizer(model, config)
    b = config.train.batch_size
    raw = SyntheticDataset(rows=b).batch(np.arange(b))
    ids, mask = Tokens(config.model.max_tokens)(raw["instruction"])
    common = {"state": torch.from_numpy(raw["state"]), "ids": ids, "mask": mask,
              "actions": torch.from_numpy(raw["actions"]),
              "target_pose": torch.from_numpy(raw["target_pose"])}  # fmt: skip
    images = torch.from_numpy(raw["images"])
    with torch.no_grad():
        features = model.vision.frame_features(images).to(torch.float16)
    batches = {"frames": common | {"images": images}, "cached": common | {"features": features}}
    times: dict[str, list[float]] = {k: [] for k in batches}
    for i in range(iters + 2):
        for key, batch in batches.items():
            t0 = time.perf_counter()
            opt.zero_grad(set_to_none=True)
            model.losses(batch, torch.randn(b, 25, 4), sample_time(b))["loss"].backward()
            opt.step()
            if i >= 2:
                times[key].append(time.perf_counter() - t0)
    return times


def train_section(threads: int, iters: int) -> str:
    """The training-step table for BENCHMARKS.md."""
    t = train_steps(threads, iters)
    frames, cached = (1e3 * np.median(t[k]) for k in ("frames", "cached"))
    return "\n".join([
        "## Reference model: a training step (`python benchmarks/model_bench.py --part train`)",
        "",
        f"Measured {date.today().isoformat()} on this 2-core machine, one run: one optimiser "
        f"step of batch 64 (forward, backward, AdamW) of configs/vla.toml's model, {iters} "
        f"steps each after 2 warm-up steps, alternating, torch with {threads} threads. The "
        "backbone is frozen in both; from the frames it runs in every step, from the cached "
        "features (`train.cache_features`) it ran once per frame before training. Reading "
        "and decoding the frames (BENCHMARKS.md, reader) is not included: it comes on top "
        "of the frames' row.",
        "",
        "| input | step p50 (ms) | speed-up |",
        "|---|---:|---:|",
        f"| the frames (backbone each step) | {frames:.0f} | 1.00x |",
        f"| cached features | {cached:.0f} | {frames / cached:.2f}x |",
    ])  # fmt: skip


def _ort_times(sessions: dict[str, Any], feed: dict, iters: int, rounds: int) -> dict:
    """Batch-1 ``session.run`` seconds per session, in alternating blocks of `iters` calls."""
    times: dict[str, list[float]] = {k: [] for k in sessions}
    for _ in range(rounds):
        for key, session in sessions.items():
            for i in range(iters + 5):
                t0 = time.perf_counter()
                session.run(None, feed)
                if i >= 5:
                    times[key].append(time.perf_counter() - t0)
    return times


def efficiency_section(threads: int, iters: int, rounds: int) -> str:
    """The temporal compression's efficiency table (issue 13) for BENCHMARKS.md.

    The reference model (configs/vla.toml) against its variant without temporal compression
    (configs/ablation-no-temporal-compression.toml), both exported and timed at batch 1 in
    onnxruntime in alternating blocks, beside the paper's -33.4% (UAV-Track VLA's 0.0571 s
    against pi0.5's 0.0857 s).
    """
    import onnxruntime as ort
    import torch

    from uavtrack.benchmark.paper import LATENCY_S
    from uavtrack.model import load_config
    from uavtrack.model.export import export_model
    from uavtrack.model.modeling import UavTrackVLA

    configs = Path(__file__).resolve().parent.parent / "configs"
    names = {"with compression (vla.toml)": "vla.toml",
             "without (ablation-no-temporal-compression.toml)":
             "ablation-no-temporal-compression.toml"}  # fmt: skip
    sessions, tokens = {}, {}
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    feed: dict[str, np.ndarray] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, file in names.items():
            config = load_config(configs / file)
            torch.manual_seed(0)
            model = UavTrackVLA(config.model).eval()
            path = Path(tmp) / file.replace(".toml", ".onnx")
            export_model(model, path, config)
            sessions[label] = ort.InferenceSession(str(path), options,
                                                   providers=["CPUExecutionProvider"])  # fmt: skip
            tokens[label] = model.num_visual_tokens
            feed = feed or _feed(path)
        times = _ort_times(sessions, feed, iters, rounds)
    stats = {k: {"mean": 1e3 * float(np.mean(v))} | _quantiles(v) for k, v in times.items()}
    full, plain = (stats[k] for k in names)
    change = {q: 100 * (full[q] - plain[q]) / plain[q] for q in ("mean", "p50", "p99")}
    paper = 100 * (LATENCY_S["UAV-Track VLA"] - LATENCY_S["pi0.5"]) / LATENCY_S["pi0.5"]
    rows = [f"| {label} | {tokens[label]} | {s['mean']:.2f} | {s['p50']:.2f} | {s['p99']:.2f} |"
            for label, s in stats.items()]  # fmt: skip
    return "\n".join([
        "## Temporal compression: efficiency "
        "(`python benchmarks/model_bench.py --part efficiency`)",
        "",
        f"Measured {date.today().isoformat()} on this 2-core machine, one run: batch-1 "
        f"`session.run` of the reference model's export with and without temporal compression "
        f"(untrained heads: latency does not depend on the weights), onnxruntime "
        f"{ort.__version__} with {threads} intra-op threads, {rounds} rounds of {iters} calls "
        "each after 5 warm-up calls, alternating.",
        "",
        "| model | visual tokens | mean (ms) | p50 | p99 |",
        "|---|---:|---:|---:|---:|",
        *rows,
        f"| change | | {change['mean']:+.1f}% | {change['p50']:+.1f}% | {change['p99']:+.1f}% |",
        f"| the paper (UAV-Track VLA against pi0.5) | 448 (pi0.5: not given) | {paper:+.1f}% | | |",
    ])  # fmt: skip


def main() -> int:
    """Runs the benchmark and rewrites the model sections of BENCHMARKS.md."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--threads", type=int, default=2, help="intra-op threads of both")
    p.add_argument("--iters", type=int, default=200, help="timed calls per variant")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma list")
    p.add_argument("--no-write", action="store_true", help="print only")
    p.add_argument("--part", choices=("latency", "train", "efficiency", "all"), default="all")
    p.add_argument("--rounds", type=int, default=5, help="alternating rounds (--part efficiency)")
    p.add_argument("--train-iters", type=int, default=10, help="timed training steps each")
    args = p.parse_args()
    import onnxruntime as ort
    import torch

    if args.part in ("train", "all"):
        text = train_section(args.threads, args.train_iters)
        print(text)
        if not args.no_write:
            write_section("model-train", text)
        if args.part == "train":
            return 0
    if args.part in ("efficiency", "all"):
        text = efficiency_section(args.threads, args.iters // args.rounds, args.rounds)
        print(text)
        if not args.no_write:
            write_section("model-efficiency", text)
        if args.part == "efficiency":
            return 0

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants.split(","):
            r = measure(name, args.threads, args.iters, Path(tmp))
            print(r, flush=True)
            rows.append(r)
    table = [
        "| variant | input | token stage | text | fusion layers | expert width x layers | "
        "visual tokens | params | ONNX MiB | onnxruntime p50 / p95 / p99 (ms) | "
        "torch eager p50 / p95 / p99 (ms) | speed-up p50 |",
        "|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        o, t = r["ort"], r["torch"]
        table.append(
            f"| {r['name']} | {r['size']} | {r['stage']} | {r['text']} | {r['fusion']} | "
            f"{r['expert']} | {r['tokens']} | "
            f"{r['params'] / 1e6:.1f} M | {r['mib']:.1f} | "
            f"{o['p50']:.2f} / {o['p95']:.2f} / {o['p99']:.2f} | "
            f"{t['p50']:.2f} / {t['p95']:.2f} / {t['p99']:.2f} | {t['p50'] / o['p50']:.2f}x |"
        )
    parts = [
        "| variant | vision (4 frames) | text | encoder (vision, text, fusion) | 10 Euler steps |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        q = r["parts"]
        text = f"{q['text']:.2f}" if "text" in q else "-"
        parts.append(
            f"| {r['name']} | {q['vision']:.2f} | {text} | {q['encode']:.2f} | {q['sample']:.2f} |"
        )
    torch_version = torch.__version__.split("+")[0]
    lines = [
        "## Reference model (`python benchmarks/model_bench.py`)",
        "",
        f"Measured {date.today().isoformat()} on this 2-core machine (shared), one run: batch-1 "
        f"step inference of the reference model (docs/MODEL.md), {args.iters} calls each after "
        f"10 warm-up calls, onnxruntime {ort.__version__} and torch {torch_version} "
        f"eager with {args.threads} intra-op threads each, in alternating blocks. One call = "
        "four 224x224 frames through the vision encoder, the instruction through the text "
        "encoder, the fusion, the grounding head and 10 Euler steps of the action expert. "
        "Goals: p99 <= 15 ms, onnxruntime >= 1.2x torch eager.",
        "",
        *table,
        "",
        "Where the time goes, torch eager p50 (ms) of the parts, same threads:",
        "",
        *parts,
    ]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section("model", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
