"""The simulated D435 shown and measured: one scene as `ideal` and as `d435`, the depth error at the
bin floor against Intel's formula, and what the model costs a capture.

    .venv/bin/python benchmarks/camera_figures.py --seed 3 --width 1280 --height 720

Writes docs/camera_scene.png (the same scene, colour and depth side by side, ideal above d435),
docs/camera_depth_error.png (the histogram of the floor's depth error, with the normal
distribution of the formula's RMS over it) and benchmarks/results/camera_model.json (the floor's
measured RMS against the formula's, the share of holes, the capture time of both models,
interleaved on the same scene so that a busy machine slows both alike, and how far the heuristic's
grasp point moves on each Level-1 object when the camera is a D435).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from support import ROOT, sim_config, write_json

from adapters.pybullet import camera_model as cm
from adapters.pybullet.world import PybulletWorld

OUT = ROOT / "benchmarks" / "results" / "camera_model.json"
SCENE_PNG = ROOT / "docs" / "camera_scene.png"
HIST_PNG = ROOT / "docs" / "camera_depth_error.png"


def make_world(model: str, args) -> PybulletWorld:
    cfg = sim_config("omni4", args.objects, camera={"width": args.width, "height": args.height, "model": model},
                     task={"num_objects": args.num_objects}, cell={"seed": args.seed})
    world = PybulletWorld(cfg.world, cfg.context)
    world.open()
    return world


def depth_colours(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    import matplotlib

    shade = matplotlib.colormaps["viridis"](np.clip((far - depth) / (far - near), 0, 1))[..., :3]
    shade[depth <= 0] = (1.0, 0.0, 0.0)   # no return: red
    return (255 * shade).astype(np.uint8)


def floor_error(ideal: PybulletWorld, d435: PybulletWorld, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Depth error and true depth of the empty bin's floor over `frames` captures."""
    clean = ideal.capture()
    u0, v0, u1, v1 = clean.bin_region
    rows, cols = slice(v0 + 10, v1 - 10), slice(u0 + 10, u1 - 10)
    errs, zs = [], []
    for _ in range(frames):
        noisy = d435.capture().depth[rows, cols]
        ok = noisy > 0
        errs.append((noisy - clean.depth[rows, cols])[ok])
        zs.append(clean.depth[rows, cols][ok])
    return np.concatenate(errs), np.concatenate(zs)


def timing(ideal: PybulletWorld, d435: PybulletWorld, frames: int) -> dict:
    """Capture time of both models on the same scene, interleaved frame by frame: wall clock and
    this process's CPU time (on a shared machine the CPU time is the steadier of the two)."""
    wall = {"ideal": [], "d435": []}
    cpu = {"ideal": [], "d435": []}
    for world in (ideal, d435):
        world.capture()   # textures loaded, buffers warm
    for _ in range(frames):
        for name, world in (("ideal", ideal), ("d435", d435)):
            start, cpu_start = time.perf_counter(), time.process_time()
            world.capture()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - cpu_start)
    out = {"frames": frames}
    for label, t in (("wall", wall), ("cpu", cpu)):
        med = {k: float(np.median(v)) for k, v in t.items()}
        out[label] = {"median_ms": {k: round(1000 * v, 1) for k, v in med.items()},
                      "cost": round(med["d435"] / med["ideal"] - 1, 3)}
    return out


def grasp_shift(args) -> dict:
    """How far the heuristic's grasp moves when the camera is a D435: each Level-1 object alone,
    `args.shift_seeds` scenes each, the same scene seen by both models; mm on the table."""
    from controller.config.registry import policies
    from policies.base import tool_target

    worlds = {m: make_world(m, args) for m in ("ideal", "d435")}
    cfg = sim_config("omni4", "ycb_l1", policy_type="heuristic", camera={"width": args.width, "height": args.height})
    policy = policies.entry("heuristic").factory_for(None)(cfg.policy, cfg.context)
    shifts: dict[str, list[float]] = {}
    try:
        for i, spec in enumerate(make_specs("ycb_l1")):
            for k in range(args.shift_seeds):
                points = {}
                for m, world in worlds.items():
                    world.specs, world.num_objects = [spec], 1
                    world.new_scene(args.seed + 100 * i + k)
                    obs = world.capture()
                    grasps = policy.plan(obs).grasps
                    if grasps:
                        target = tool_target(grasps[0], obs)
                        points[m] = (target.x_m, target.y_m)
                if len(points) == 2:
                    (x0, y0), (x1, y1) = points["ideal"], points["d435"]
                    shifts.setdefault(spec.name, []).append(1000 * math.hypot(x1 - x0, y1 - y0))
    finally:
        for world in worlds.values():
            world.close()
    every = [v for vs in shifts.values() for v in vs]
    return {"scenes_per_object": args.shift_seeds, "median_mm": round(float(np.median(every)), 1),
            "p90_mm": round(float(np.percentile(every, 90)), 1), "max_mm": round(float(np.max(every)), 1),
            "per_object_median_mm": {k: round(float(np.median(v)), 1) for k, v in shifts.items()}}


def make_specs(objects: str):
    from adapters.pybullet.objects import resolve_set

    return resolve_set(objects)


def plot(names: list[str], crop: list[np.ndarray], err: np.ndarray, z: np.ndarray, formula: float, rms: float,
         width: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 11.5))
    for ax, name, img in zip(axes, names, crop):
        ax.imshow(img)
        ax.set_title(f"[camera] model = \"{name}\": colour | depth (red: no return)", fontsize=10)
        ax.axis("off")
    fig.tight_layout()
    SCENE_PNG.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(SCENE_PNG, dpi=90)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    mm = 1000 * err
    ax.hist(mm, bins=np.arange(-20.5, 21.5, 1.0), density=True, color="#4c72b0", alpha=0.8,
            label=f"simulated D435, {len(mm)} floor pixels: RMS {1000 * rms:.2f} mm")
    x = np.linspace(-20, 20, 400)
    s = 1000 * formula
    ax.plot(x, np.exp(-x ** 2 / (2 * s * s)) / (s * math.sqrt(2 * math.pi)), color="#dd8452",
            label=f"Intel's formula at {float(np.median(z)):.2f} m, {width} px wide: RMS {s:.2f} mm")
    ax.set_xlabel("depth error at the bin floor (mm; 1 mm units)")
    ax.set_ylabel("density")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HIST_PNG, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--objects", default="ycb_l1+ycb_l2")
    ap.add_argument("--num-objects", type=int, default=10)
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--frames", type=int, default=8, help="frames for the floor's error")
    ap.add_argument("--timing-frames", type=int, default=40, help="frames of each model for the capture time")
    ap.add_argument("--shift-seeds", type=int, default=10,
                    help="scenes per Level-1 object for the heuristic's grasp shift (0: skip)")
    ap.add_argument("--figures", action=argparse.BooleanOptionalAction, default=True,
                    help="write the two PNGs under docs/ (--no-figures: the JSON only)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    ideal, d435 = make_world("ideal", args), make_world("d435", args)
    try:
        err, z = floor_error(ideal, d435, args.frames)          # before any object is dropped
        for world in (ideal, d435):
            world.new_scene(args.seed)
        shots = {"ideal": ideal.capture(), "d435": d435.capture()}
        cost = timing(ideal, d435, args.timing_frames)
        camera = d435.truth()["camera"]
        region = shots["ideal"].bin_region
    finally:
        ideal.close()
        d435.close()

    formula = float(np.sqrt(np.mean(cm.depth_rms_m(z, args.width) ** 2)))
    rms = float(np.sqrt(np.mean(err ** 2)))
    holes = {name: round(float((o.depth[region[1]:region[3], region[0]:region[2]] <= 0).mean()), 4)
             for name, o in shots.items()}

    # the scene: colour | depth, ideal above d435
    floor = float(np.median(shots["ideal"].depth[region[1]:region[3], region[0]:region[2]]))
    rows = [np.concatenate([o.rgb, depth_colours(o.depth, floor - 0.25, floor + 0.01)], axis=1) for o in shots.values()]
    u0, v0, u1, v1 = region
    crop = [r[:, list(range(u0, u1)) + list(range(args.width + u0, args.width + u1))] for r in rows]
    if args.figures:
        plot(list(shots), crop, err, z, formula, rms, args.width)
    doc = {"schema": "graspcell.bench.camera_model/1", "args": {k: str(v) for k, v in vars(args).items()},
           "floor": {"pixels": int(len(err)), "depth_m": round(float(np.median(z)), 4), "rms_mm": round(1000 * rms, 3),
                     "formula_rms_mm": round(1000 * formula, 3), "mean_mm": round(1000 * float(err.mean()), 3)},
           "holes_in_bin_region": holes, "camera": camera, "capture": cost,
           "heuristic_grasp_shift": grasp_shift(args) if args.shift_seeds else None,
           "figures": [str(SCENE_PNG.relative_to(ROOT)), str(HIST_PNG.relative_to(ROOT))] if args.figures else []}
    write_json(args.out, doc)
    print(json.dumps({k: doc[k] for k in ("floor", "holes_in_bin_region", "capture", "heuristic_grasp_shift")}, indent=1))
    print(f"wrote {args.out}" + (f", {SCENE_PNG.relative_to(ROOT)}, {HIST_PNG.relative_to(ROOT)}" if args.figures else ""))


if __name__ == "__main__":
    main()
