"""What the depth-line rules of the learned policies cost per plan: `fit_check` and `centre_grasps`
(policies/depth_lines.py) on 5,000 grasps (the policies' `max_grasps`), each centred on one of 10
boxes in a 1280x720 depth frame 1 m under the camera, as a learned map's best grasps lie on objects.
CPU time of this process (the least of `--repeats`), so other jobs on the machine do not inflate it.

    .venv/bin/python benchmarks/depth_lines_speed.py --out benchmarks/results/depth_lines_speed.json
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from support import RESULTS, write_json

from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.core.profiles import PROFILES
from adapters.core.values import Observation
from policies.depth_lines import centred_on_object, fits_between_fingers

W, H = 1280, 720


def scene(grasps: int, seed: int) -> tuple[Observation, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    cam = CameraModel(Intrinsics.d435().scaled(W, H), overhead_pose(1.0))
    depth = np.ones((H, W), np.float32)
    for _ in range(10):   # 10 boxes of about 17 x 9 cm, 7 cm high
        u, v = rng.integers(300, 980), rng.integers(100, 620)
        depth[v - 40:v + 40, u - 80:u + 80] = 0.93
    obs = Observation(np.zeros((H, W, 3), np.uint8), depth, cam, (280, 0, 1000, 720), gripper=PROFILES["omni4"])
    on = np.argwhere(depth < 1)[rng.integers(0, int((depth < 1).sum()), grasps)]
    return obs, on[:, 1].astype(float), on[:, 0].astype(float), rng.uniform(0, np.pi, grasps)


def cpu_ms(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return round(1000 * best, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(RESULTS / "depth_lines_speed.json"))
    args = ap.parse_args()
    obs, u, v, a = scene(args.grasps, args.seed)
    rows = {"fit_check": cpu_ms(lambda: fits_between_fingers(obs, u, v, a, 0.01, 0.05), args.repeats),
            "centre_grasps": cpu_ms(lambda: centred_on_object(obs, u, v, a, 0.05), args.repeats)}
    for name, ms in rows.items():
        print(f"{name:14s} {ms:6.1f} ms CPU for {args.grasps} grasps")
    path = write_json(args.out, {"benchmark": "depth_lines_speed", "frame": f"{W}x{H}", "grasps": args.grasps,
                                 "repeats": args.repeats, "seed": args.seed, "cpu_ms": rows,
                                 "python": platform.python_version()})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
