"""Renderer benchmark: ours against PyBullet's ER_TINY_RENDERER, side by side.

Both draw the same town view (same buildings, street furniture, actors and camera pose) in one
run; closed-loop expert evaluation is timed with and without rendering. Writes its table into
BENCHMARKS.md.

    python benchmarks/render_bench.py            # installs pybullet if missing (bench only)
"""

from __future__ import annotations

import importlib
import json
import math
import os
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

import uavtrack
from uavtrack import _core

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sections import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def pybullet():
    """Imports pybullet, installing it first if needed (a benchmark-only dependency)."""
    try:
        return importlib.import_module("pybullet")
    except ImportError:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "pybullet"], check=True)
        return importlib.import_module("pybullet")


def camera_pose(uav):
    """Eye, forward and up of the UAV camera (0.5 m below, pitched -15 deg), world frame."""
    x, y, z, yaw = (float(v) for v in uav)
    pitch = math.radians(-15.0)
    eye = np.array([x, y, z - 0.5])
    fwd = np.array(
        [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
    )
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return eye, fwd, np.cross(fwd, left)


def build_pybullet_scene(p, town: uavtrack.Town, world: _core.World) -> int:
    """Our town's buildings, trunks, canopies and actors as PyBullet boxes and spheres."""
    count = 0

    def box(center, half, rgba):
        nonlocal count
        v = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=rgba)
        p.createMultiBody(baseMass=0, baseVisualShapeIndex=v, basePosition=list(center))
        count += 1

    for b in town.buildings():
        box(b[:3], b[3:6], [*(b[6:9] / 255.0), 1.0])
    for kind, x, y, height, radius, canopy in town.obstacles():
        trunk = height - 1.8 * canopy if kind == 1 else height
        box([x, y, trunk / 2], [radius, radius, trunk / 2], [0.35, 0.25, 0.16, 1])
        if kind == 1:
            v = p.createVisualShape(
                p.GEOM_SPHERE, radius=float(canopy), rgbaColor=[0.2, 0.45, 0.2, 1]
            )
            p.createMultiBody(
                baseMass=0, baseVisualShapeIndex=v, basePosition=[x, y, trunk + 0.8 * canopy]
            )
            count += 1
    state = world.actor_state()
    movers = []
    for pose, half in zip(state["poses"], state["half_extents"], strict=True):
        v = p.createVisualShape(p.GEOM_BOX, halfExtents=list(half), rgbaColor=[0.8, 0.2, 0.2, 1])
        quat = p.getQuaternionFromEuler([0, 0, float(pose[3])])
        movers.append(
            p.createMultiBody(
                baseMass=0,
                baseVisualShapeIndex=v,
                basePosition=list(pose[:3]),
                baseOrientation=quat,
            )
        )
        count += 1
    ground = p.createVisualShape(
        p.GEOM_BOX, halfExtents=[400, 400, 0.05], rgbaColor=[0.3, 0.3, 0.3, 1]
    )
    p.createMultiBody(baseMass=0, baseVisualShapeIndex=ground, basePosition=[0, 0, -0.05])
    return count, movers


def time_pybullet(p, uav, movers, width: int, height: int, frames: int) -> float:
    """Frames per second of ER_TINY_RENDERER, moving the 50 actors a little every frame."""
    eye, fwd, up = camera_pose(uav)
    view = p.computeViewMatrix(list(eye), list(eye + fwd), list(up))
    vfov = _core.camera_model()["vfov_deg"]
    proj = p.computeProjectionMatrixFOV(fov=vfov, aspect=width / height, nearVal=0.05, farVal=220.0)
    p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER)
    t0 = time.perf_counter()
    for k in range(frames):
        for i, m in enumerate(movers):
            pos, orn = p.getBasePositionAndOrientation(m)
            p.resetBasePositionAndOrientation(
                m, [pos[0] + 0.01 * math.sin(k + i), pos[1], pos[2]], orn
            )
        p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER)
    return frames / (time.perf_counter() - t0)


def closed_loop(images: bool, roads: str, steps: int = 30, n: int = 16) -> float:
    """Expert steps per second of N worlds stepped together on 2 threads."""
    specs = uavtrack.episode_grid(
        uavtrack.resolve_towns("all"),
        episodes_per_cell=n // 6 + 1,
        horizon=10_000,
        tolerance=10_000,
        roads=roads,
    )[:n]
    vec = uavtrack.VecEnv(specs, threads=2, images=images)
    vec.reset()
    t0 = time.perf_counter()
    for _ in range(steps):
        vec.step(vec.expert_actions())  # with images, the observation holds every world's frames
    return steps * n / (time.perf_counter() - t0)


def best_of(measure, *args, rounds: int = 3) -> float:
    """The highest of `rounds` rates `measure(*args)`: the run least disturbed by other work."""
    return max(measure(*args) for _ in range(rounds))


def ours_fps(text: str, frames: int, native: bool, threads: int) -> float:
    """Our renderer's frames per second on a spec's start view."""
    return frames / _core.benchmark_render(text, frames, native, threads)


def render_rows(p, roads: str) -> tuple[int, list[tuple[str, float, float, float]]]:
    """PyBullet's and our frames per second on the Town05 view of one road source."""
    spec = uavtrack.sample_spec("Town05", 3, "vehicle", "suitable", roads=roads)
    text = json.dumps(spec)
    world = _core.World(text)
    p.resetSimulation()
    shapes, movers = build_pybullet_scene(p, uavtrack.Town(spec["town"], roads=roads), world)
    uav = world.observation()["uav_pose"]
    rows = []
    for label, (w, h), native, pb_frames, ours_frames in (
        ("224x168", (224, 168), False, 30, 4000),
        ("800x600", (800, 600), True, 4, 300),
    ):
        pb = best_of(time_pybullet, p, uav, movers, w, h, pb_frames)
        ours2 = best_of(ours_fps, text, ours_frames, native, 2)
        ours1 = best_of(ours_fps, text, ours_frames, native, 1)
        rows.append((label, pb, ours1, ours2))
        print(f"{roads} {label}: pybullet {pb:.1f} fps, ours {ours1:.0f} / {ours2:.0f} fps")
    return shapes, rows


def goal(ratio: float, wanted: float) -> str:
    """The word "met", or by how much a speed-up goal is missed."""
    return "met" if ratio >= wanted else f"not met ({ratio:.1f}x)"


def main() -> int:
    """Runs everything on both road sources and writes the table."""
    p = pybullet()
    p.connect(p.DIRECT)
    measured = {roads: render_rows(p, roads) for roads in ("procedural", "carla")}
    p.disconnect()
    loops = {r: (best_of(closed_loop, True, r), best_of(closed_loop, False, r)) for r in measured}
    for roads, (with_images, without) in loops.items():
        print(f"{roads} closed loop: {with_images:.0f} / {without:.0f} steps/s, images / none")
    shapes = " and ".join(f"{n} on the {r} roads" for r, (n, _) in measured.items())
    lines = [
        "## Renderer (`python benchmarks/render_bench.py`)",
        "",
        f"Measured {date.today().isoformat()} on {os.cpu_count()} cores, the best of 3 runs of "
        "each. The same "
        'Town05 view (spec seed 3) on each road source (`--roads`, docs/PROTOCOL.md "Towns"): '
        "our town's buildings, trunks, canopies and the 50 actors "
        f"(PyBullet shapes: {shapes}; its actors move every frame) and the same camera pose. "
        "PyBullet's "
        "`ER_TINY_RENDERER` draws boxes and spheres; ours draws the full scene (roads, markings, "
        "crossings, window bands, figures, sky, fog, rain). Ours at 224x168 renders the policy "
        "frame (224x224 with the padding).",
        "",
        "| roads | resolution | PyBullet TinyRenderer | ours, 1 thread | ours, 2 threads "
        "| ratio (2 threads) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for roads, (_, rows) in measured.items():
        for label, pb, o1, o2 in rows:
            lines.append(
                f"| {roads} | {label} | {pb:,.1f} fps | {o1:,.0f} fps | {o2:,.0f} fps "
                f"| {o2 / pb:,.0f}x |"
            )
    lines += [
        "",
        "| closed-loop expert evaluation, 16 worlds, 2 threads | roads | steps/s |",
        "|---|---|---:|",
    ]
    for roads, (with_images, without) in loops.items():
        lines += [
            f"| with rendering (one new policy frame per step, 4-frame history) | {roads} "
            f"| {with_images:,.0f} |",
            f"| without rendering (peer) | {roads} | {without:,.0f} |",
            f"| ratio | {roads} | {with_images / without:.2f}x |",
        ]
    goals = []
    for roads, (_, rows) in measured.items():
        small, native = (o2 / pb for _, pb, _, o2 in rows)
        loop = "met" if loops[roads][0] >= 1000 else "not met"
        goals.append(
            f"{roads}: >= 50x PyBullet at 224x168 {goal(small, 50)}, >= 20x at 800x600 "
            f"{goal(native, 20)}, >= 1,000 closed-loop steps/s with rendering {loop}"
        )
    lines += ["", "Goals (2 threads): " + "; ".join(goals) + "."]
    section = "\n".join(lines)
    write_section("render", section)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
