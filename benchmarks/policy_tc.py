"""t_c per policy on 1280x720 frames of a bin with 10 objects: fcn (paper, fast), sampling_cnn, heuristic.

    nice -n 10 .venv/bin/python benchmarks/policy_tc.py [--frames 20] [--slow-frames 3] [--seed 0]

Frames are the seeded synthetic bin scenes of benchmarks/policy_tc_heuristic.py (a white bin of
800x600 px, 10 dark boxes and ellipses), identical for every policy. t_c is `Policy.plan`'s own clock
(image in hand to ranking done); torch runs with as many threads as the machine has cores. Figures:
median, 90th percentile and minimum per policy (the minimum is the least disturbed by other processes).

Equal density: `sampling_cnn` is given as many centres as the fcn's dense pass has output cells over
the same region (18 angles each), so the ratio of their t_c is the FCN's speed-up at equal density
(reported from the medians, and from the minima, which other processes disturb least). For `fast`
that is 7,676 crops a frame (stride 8 frame px over the 800x600 bin plus half-crop margins).
The paper network's sampling runs take seconds a frame, so they use `--slow-frames` frames.
The networks are randomly initialised: t_c does not depend on the weights.
Writes benchmarks/results/policy_tc_<N>thread(s).json.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from support import ROOT, write_json  # noqa: E402

from adapters.core.values import Observation  # noqa: E402
from adapters.core.camera import CameraModel, Intrinsics  # noqa: E402
from controller.config import registry  # noqa: E402
from controller.config.compose import build_config  # noqa: E402
from policy_tc_heuristic import BIN, H, W, scene  # noqa: E402


def stats(times_s: list[float]) -> dict:
    ms = sorted(1000 * t for t in times_s)
    return {"frames": len(ms), "median_ms": round(statistics.median(ms), 2),
            "p90_ms": round(ms[math.ceil(0.9 * len(ms)) - 1], 2),  # nearest rank
            "min_ms": round(ms[0], 2), "max_ms": round(ms[-1], 2)}


def make_policy(policy: dict, seed: int):
    cfg = build_config({"world": {"type": "scripted"}, "gripper": {"type": "omni4"}, "bus": {"enabled": False},
                        "cell": {"seed": seed}, "policy": policy}, "<benchmark>")
    p = registry.policies.entry(policy["type"]).factory_for(None)(cfg.policy, cfg.context)
    p.load()
    return p


def measure(policy, obs: list[Observation]) -> dict:
    policy.plan(obs[0])  # first call: allocations, caches
    times, cpu, grasps = [], [], []
    for o in obs:
        c0 = time.process_time()
        plan = policy.plan(o)
        cpu.append(time.process_time() - c0)
        times.append(plan.t_c_s)
        grasps.append(len(plan.grasps))
    # CPU seconds per plan: with one thread, what the wall time would be on a quiet core
    return {**stats(times), "cpu_median_ms": round(1000 * statistics.median(cpu), 2),
            "mean_grasps": round(statistics.mean(grasps), 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--slow-frames", type=int, default=3, help="frames for the paper network's sampling runs")
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-paper", action="store_true")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1,
                    help="torch threads (default: cores; 1 gives load-robust CPU-time figures)")
    args = ap.parse_args()
    if args.frames < 20:
        ap.error("--frames: at least 20, so that the 90th percentile means something")

    import torch

    from policies.fcn.checkpoint import make_sidecar, save_model
    from policies.fcn.network import build

    threads = args.threads
    torch.set_num_threads(threads)
    rng = np.random.default_rng(args.seed)
    camera = CameraModel(Intrinsics.d435())
    obs = [Observation(scene(rng, args.objects), None, camera, BIN, i) for i in range(args.frames)]
    results: dict[str, dict] = {}

    def run(label: str, policy: dict, frames: list[Observation]) -> dict:
        r = measure(make_policy(policy, args.seed), frames)
        results[label] = r
        print(f"{label:34s} median {r['median_ms']:9.2f} ms  p90 {r['p90_ms']:9.2f}  min {r['min_ms']:9.2f}"
              f"  cpu {r['cpu_median_ms']:9.2f}  ({r['frames']} frames)", flush=True)
        return r

    for name in ("heuristic", "random"):
        if name in registry.policies.names():
            run(name, {"type": name}, obs)
    with tempfile.TemporaryDirectory() as tmp:
        archs = ["fast"] + ([] if args.skip_paper else ["paper"])
        for arch in archs:
            torch.manual_seed(args.seed)
            net = build(arch).eval()
            path = save_model(net, Path(tmp) / arch, make_sidecar(net, crop_px=160, seed=args.seed))
            base = {"model": str(path), "threads": threads}
            for region in ("bin", "frame"):
                fcn = make_policy({"type": "fcn", "region": region, **base}, args.seed)
                probs, _, _ = fcn.success_map(obs[0])
                cells = probs.shape[1] * probs.shape[2]
                r = run(f"fcn {arch} ({region})", {"type": "fcn", "region": region, **base}, obs)
                r["cells"], r["predictions"] = cells, cells * 18
            # equal density: as many crops as the dense pass over the bin region has cells
            cells = results[f"fcn {arch} (bin)"]["cells"]
            frames = obs if arch == "fast" else obs[: max(1, args.slow_frames)]
            r = run(f"sampling_cnn {arch} ({cells} crops)",
                    {"type": "sampling_cnn", "region": "bin", "samples": cells, **base}, frames)
            r["cells"], r["predictions"] = cells, cells * 18
            r["speedup_of_fcn"] = round(r["median_ms"] / results[f"fcn {arch} (bin)"]["median_ms"], 1)
            # the ratio of the minima: the least disturbed by other processes on a shared machine
            r["speedup_of_fcn_min"] = round(r["min_ms"] / results[f"fcn {arch} (bin)"]["min_ms"], 1)
            print(f"  fcn {arch} is {r['speedup_of_fcn']}x faster than sampling at equal density"
                  f" (medians; {r['speedup_of_fcn_min']}x from the minima)", flush=True)
    out = {
        "benchmark": "policy_tc", "frame": f"{W}x{H}", "bin_region": BIN, "objects": args.objects, "seed": args.seed,
        "torch": torch.__version__, "threads": threads, "cpus": os.cpu_count(), "python": platform.python_version(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "policies": results,
    }
    path = ROOT / "benchmarks" / "results" / f"policy_tc_{threads}thread{'s' if threads > 1 else ''}.json"
    write_json(path, out)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
