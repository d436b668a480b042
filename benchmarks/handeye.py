"""Hand-eye calibration against known truth: how far the recovered camera-to-base transform is from
the truth, and the residual the fit reports, on synthetic poses and in the simulated cell.

    .venv/bin/python benchmarks/handeye.py --seeds 10 --samples 20 --sim-seeds 8 --sim-samples 12

- synthetic: benchmarks/handeye_rig.py: a camera 1.2 m above the base tilted 4 degrees, the
  board's corners projected with the paper's D435 intrinsics plus `--pixel-noise` px, the arm's
  reported poses off by `--robot-noise-mm` (the UR5's repeatability) — one rig per seed;
- sim: the pybullet cell's own overhead camera renders a ChArUco board held by the tool at
  seeded poses (benchmarks/handeye_board.py), the arm off by the same repeatability; the frames go
  through `graspcell calibrate handeye` (ArUco/ChArUco detection, solvePnP, calibrateHandEye,
  the reprojection refinement) as a real cell's would.

Prints a table and writes benchmarks/results/handeye.json.
"""

from __future__ import annotations

import argparse
import math
import platform
import tempfile
from pathlib import Path

import numpy as np

from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.real.calibration import BoardSpec, hand_eye, load_calibration, matrix_to_pose, pose_to_matrix, rotation_angle_deg
from adapters.real.calibration_data import write_samples
from controller.cli.main import main as graspcell
from handeye_rig import SyntheticRig
from support import write_json

OUT = Path(__file__).resolve().parent / "results" / "handeye.json"
CELL = str(Path(__file__).resolve().parent.parent / "config" / "cells" / "ur5_rg6_d435.toml")


def errors(found: np.ndarray, truth: np.ndarray, intrinsics: Intrinsics, table_z: float) -> dict:
    """The error of the camera's position and rotation, and the largest error where it matters:
    points of the table seen over the whole image, mapped by the fit instead of the truth."""
    k = intrinsics
    u, v = np.meshgrid(np.linspace(0, k.width - 1, 9), np.linspace(0, k.height - 1, 5))
    rays = np.stack([(u.ravel() - k.cx) / k.fx, (v.ravel() - k.cy) / k.fy, np.ones(u.size)])
    dirs = truth[:3, :3] @ rays                                   # each pixel's ray to the table plane
    depth = (table_z - truth[2, 3]) / dirs[2]
    cam_points = np.vstack([rays * depth, np.ones(u.size)])
    table_err = np.linalg.norm(((found - truth) @ cam_points)[:3], axis=0)
    return {"translation_mm": round(1000 * float(np.linalg.norm(found[:3, 3] - truth[:3, 3])), 4),
            "rotation_deg": round(rotation_angle_deg(found[:3, :3].T @ truth[:3, :3]), 4),
            "table_error_mm": round(1000 * float(table_err.max()), 4)}


def synthetic(seed: int, args) -> dict:
    rig = SyntheticRig(seed=seed, pixel_noise_px=args.pixel_noise, robot_noise_m=args.robot_noise_mm / 1000,
                       robot_noise_deg=args.robot_noise_deg)
    poses, views = rig.samples(args.samples)
    fit = hand_eye(poses, views, rig.intrinsics, rig.spec)
    return {"seed": seed, **errors(fit.transform, rig.truth, rig.intrinsics, 0.0), "residual_mm": round(fit.residual_mm, 4),
            "max_residual_mm": round(fit.max_residual_mm, 4), "reprojection_px": round(fit.reprojection_px, 4)}


def simulated(seed: int, args, work: Path) -> dict:
    from handeye_board import board_tcp_poses, render_board_frames

    spec = BoardSpec()
    camera = CameraModel(Intrinsics.d435(), overhead_pose(1.0))
    w, h = spec.size_m
    on_tcp = pose_to_matrix([-w / 2, -h / 2, 0.05, 0.0, 0.0, 0.0])
    reported = board_tcp_poses(args.sim_samples, seed=seed)
    rng = np.random.default_rng(seed)
    actual = [m @ pose_to_matrix(list(rng.normal(0, args.robot_noise_mm / 1000, 3)) +
                                 list(rng.normal(0, math.radians(args.robot_noise_deg), 3))) for m in reported]
    frames = render_board_frames(camera, spec, actual, on_tcp, work / f"render{seed}")
    samples = write_samples(work / f"samples{seed}", camera.intrinsics, spec,
                            [(rgb, matrix_to_pose(m)) for rgb, m in zip(frames, reported)])
    out = work / f"calibration{seed}.json"
    if graspcell(["calibrate", "handeye", str(samples), "--config", CELL, "--out", str(out), "--table-z", "0"]) != 0:
        raise SystemExit("graspcell calibrate failed")
    cal = load_calibration(out)
    return {"seed": seed, **errors(cal.camera_to_base, camera.pose, camera.intrinsics, 0.0), "residual_mm": cal.residual_mm,
            "max_residual_mm": cal.max_residual_mm, "reprojection_px": cal.notes.get("reprojection_px"),
            "images_without_board": cal.notes.get("images_without_board")}


def summary(rows: list[dict]) -> dict:
    keys = ("translation_mm", "rotation_deg", "table_error_mm", "residual_mm", "max_residual_mm")
    if not rows:
        return {}
    return {k: {"mean": round(float(np.mean([r[k] for r in rows])), 4), "max": round(float(np.max([r[k] for r in rows])), 4)}
            for k in keys}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--samples", type=int, default=20, help="robot poses per synthetic calibration")
    ap.add_argument("--sim-samples", type=int, default=12, help="rendered poses per simulated calibration")
    ap.add_argument("--sim-seeds", type=int, default=8)
    ap.add_argument("--pixel-noise", type=float, default=0.3)
    ap.add_argument("--robot-noise-mm", type=float, default=0.1)
    ap.add_argument("--robot-noise-deg", type=float, default=0.01)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    syn = [synthetic(s, args) for s in range(args.seeds)]
    with tempfile.TemporaryDirectory() as tmp:
        sim = [simulated(s, args, Path(tmp)) for s in range(args.sim_seeds)]
    doc = {"benchmark": "handeye", "python": platform.python_version(), "args": {k: v for k, v in vars(args).items() if k != "out"},
           "synthetic": {"summary": summary(syn), "runs": syn}, "simulated": {"summary": summary(sim), "runs": sim}}
    print(f"{'':10} {'camera mm':>16} {'camera deg':>16} {'table max mm':>16} {'residual mm RMS':>16} "
          f"{'max residual mm':>16}   (mean / max over runs)")
    for name, rows in (("synthetic", syn), ("simulated", sim)):
        if not rows:
            continue
        s = summary(rows)
        print(f"{name:10} " + " ".join(f"{s[k]['mean']:>7.3f} / {s[k]['max']:<6.3f}" for k in
                                        ("translation_mm", "rotation_deg", "table_error_mm", "residual_mm",
                                         "max_residual_mm")))
    write_json(args.out, doc)
    print(args.out)


if __name__ == "__main__":
    main()
