"""t_c of the policies that need no training, on 1280x720 frames of a cluttered white bin.

    nice -n 10 .venv/bin/python benchmarks/policy_tc_heuristic.py [--frames 40] [--objects 10] [--seed 0]

Each frame is synthetic and seeded: a grey table, the white bin (the observation's bin region) with
shading and sensor noise, and `--objects` dark rotated boxes and ellipses dropped in it. t_c is
`Policy.plan`'s own clock (image in hand to ranking done), per frame; the figures are its median,
90th percentile and minimum (the minimum is the least disturbed by other processes on the machine).
The heuristic's target is <= 10 ms per 1280x720 frame. Writes benchmarks/results/policy_tc_heuristic.json.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys

import cv2
import numpy as np

from support import ROOT, write_json  # noqa: E402

from adapters.core.values import Observation  # noqa: E402
from adapters.core.camera import CameraModel, Intrinsics  # noqa: E402
from controller.config import registry  # noqa: E402
from controller.config.compose import build_config  # noqa: E402

W, H = 1280, 720
BIN = (240, 60, 1040, 660)


def scene(rng: np.random.Generator, objects: int) -> np.ndarray:
    img = np.full((H, W, 3), 110, np.uint8)                           # the table
    u0, v0, u1, v1 = BIN
    shade = np.linspace(235, 255, u1 - u0, dtype=np.float32)[None, :, None]
    img[v0:v1, u0:u1] = np.broadcast_to(shade, (v1 - v0, u1 - u0, 3)).astype(np.uint8)
    for _ in range(objects):
        centre = (float(rng.uniform(u0 + 40, u1 - 40)), float(rng.uniform(v0 + 40, v1 - 40)))
        size = (float(rng.uniform(30, 180)), float(rng.uniform(25, 90)))
        angle = float(rng.uniform(0, 180))
        colour = tuple(int(c) for c in rng.integers(0, 120, 3))
        if rng.random() < 0.5:
            cv2.fillPoly(img, [np.round(cv2.boxPoints((centre, size, angle))).astype(np.int32)], colour)
        else:
            cv2.ellipse(img, (centre, size, angle), colour, -1)
    noise = rng.normal(0, 3, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def measure(policy_type: str, frames: list[np.ndarray], seed: int) -> dict:
    cfg = build_config({"world": {"type": "scripted"}, "gripper": {"type": "omni4"}, "bus": {"enabled": False},
                        "cell": {"seed": seed}, "policy": {"type": policy_type}}, "<benchmark>")
    policy = registry.policies.entry(policy_type).factory_for(None)(cfg.policy, cfg.context)
    policy.load()
    camera = CameraModel(Intrinsics.d435())
    obs = [Observation(f, None, camera, BIN, i) for i, f in enumerate(frames)]
    policy.plan(obs[0])                                               # first call: imports, caches
    times, grasps = [], []
    for o in obs:
        plan = policy.plan(o)
        times.append(plan.t_c_s)
        grasps.append(len(plan.grasps))
    times_ms = sorted(1000 * t for t in times)
    return {
        "frames": len(times_ms),
        "median_ms": round(statistics.median(times_ms), 3),
        "p90_ms": round(times_ms[int(0.9 * (len(times_ms) - 1))], 3),
        "min_ms": round(times_ms[0], 3),
        "max_ms": round(times_ms[-1], 3),
        "mean_grasps": round(statistics.mean(grasps), 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.frames < 20:
        ap.error("--frames: at least 20, so that the 90th percentile means something")
    rng = np.random.default_rng(args.seed)
    frames = [scene(rng, args.objects) for _ in range(args.frames)]
    out = {
        "benchmark": "policy_tc_heuristic",
        "frame": f"{W}x{H}", "bin_region": BIN, "objects": args.objects, "seed": args.seed,
        "python": platform.python_version(), "opencv": cv2.__version__, "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),  # other processes inflate p90: read it beside this
        "policies": {name: measure(name, frames, args.seed) for name in ("heuristic", "random")},
    }
    for name, r in out["policies"].items():
        print(f"{name:10s} t_c median {r['median_ms']:.2f} ms  p90 {r['p90_ms']:.2f} ms  min {r['min_ms']:.2f} ms"
              f"  ({r['frames']} frames, {r['mean_grasps']} grasps/frame)")
    path = ROOT / "benchmarks" / "results" / "policy_tc_heuristic.json"
    write_json(path, out)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
