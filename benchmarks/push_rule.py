"""How often the push rule's push (policies/push.py) leaves a wall- or corner-bound object where a
grasp can take it, in the pybullet cell: single objects placed against a wall or in a corner of the
pick bin, the rule asked for a push, the fingers closed and the push made; then the same rule's grasp
test and the walls' distances are read again. Figures, not asserts.

Each placement is tried three ways: `plain` (the rule offering only straight pushes from beside the
object), `press` (only press-and-drag, policies/push_drag.py) and `choice` (both, ranked as the rule
ranks them); with the arm exact and with its default execution error (2 cm, 0.08 rad).

    nice -n 5 .venv/bin/python benchmarks/push_rule.py [--trials N]

Prints a table and writes benchmarks/results/push_rule.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from support import sim_config  # noqa: E402

from adapters.pybullet.config import EXACT_ARM  # noqa: E402
from adapters.pybullet.grippers import PybulletGripper  # noqa: E402
from adapters.pybullet.world import PybulletWorld  # noqa: E402
from policies.base import push_target  # noqa: E402
from policies.push import GeometricPush, _Planner  # noqa: E402
from policies.push_scene import fingers_of  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "push_rule.json"
OBJECTS = ("tennis_ball", "baseball", "apple", "orange", "potted_meat_can", "sugar_box", "mustard_bottle", "cracker_box")
MODES = {"plain": ("plain",), "press": ("press",), "choice": ("plain", "press")}
ARMS = ("exact", "default")
PLACES = ("corner", "wall")


def open_cell(gripper: str = "omni4", exact: bool = True):
    cfg = sim_config(gripper, "ycb_l1+ycb_l2", policy_type="heuristic", world=EXACT_ARM if exact else {})
    world = PybulletWorld(cfg.world, cfg.context)
    world.open()
    tool = PybulletGripper(cfg.gripper, world, gripper)
    world.mount(tool)
    return cfg, world, tool


def wall_gaps(cfg, xy) -> tuple[float, float]:
    """Distance of a centre to the nearest x wall and the nearest y wall of the pick bin."""
    hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
    return hx - abs(xy[0]), hy - abs(xy[1])


def graspable(rule: GeometricPush, obs) -> bool | None:
    """Whether the rule's grasp test takes the one object seen now (None: nothing seen)."""
    scene = rule.scene(obs)
    if scene is None or not scene.blobs:
        return None
    fingers = fingers_of(obs, rule.cfg.push_finger_thickness_m, 0.15)
    blob = max(scene.blobs, key=lambda b: b.us.size)
    planner = _Planner(rule.cfg, scene, fingers, rule.grasp_test, blob)
    return planner.reason() is None


def trial(cfg, world, tool, rule: GeometricPush, name: str, xy, yaw: float = 0.0, seed: int = 0) -> dict:
    """Place `name` at `xy`, push once as the rule says, and report what came of it."""
    world.scene.clear_objects()
    world.home()
    world.tool.reseed(seed)          # the same execution error for each mode of a placement
    spec = next(s for s in world.specs if s.name == name)
    world.place_object(spec, xy, yaw)
    (x0, y0, _), = world.poses()
    obs = world.capture()
    before = graspable(rule, obs)
    push = rule.choose(obs)
    row = {"object": name, "xy": [round(x0, 4), round(y0, 4)], "gaps_before_m": [round(g, 4) for g in wall_gaps(cfg, (x0, y0))],
           "graspable_before": before, "push": None}
    if push is None:
        return row
    tool.grip(tool.profile.default_force_n)        # as the cycle does before it pushes
    motion = world.push(push_target(push, obs))
    tool.release()
    world.home()
    poses = world.poses()
    row["push"] = {"reason": push.reason, "press": push.press, "angle_deg": round(math.degrees(push.angle), 1), "length_m": round(push.length_m, 3),
                   "collided": motion.collided, "stopped_by": world.truth().get("stopped_by")}
    if not poses:
        row["left_bin"] = True
        return row
    (x1, y1, _), = poses
    gaps = wall_gaps(cfg, (x1, y1))
    row.update(gaps_after_m=[round(g, 4) for g in gaps], moved_m=round(math.hypot(x1 - x0, y1 - y0), 4),
               farther_from_both=all(a > b + 0.005 for a, b in zip(gaps, row["gaps_before_m"])),
               farther_from_one=any(a > b + 0.005 for a, b in zip(gaps, row["gaps_before_m"])),
               graspable_after=graspable(rule, world.capture()))
    return row


def placements(cfg, name: str, spec_half: float, n: int):
    """`n` places per kind: corners (all four, cycling) and walls, `spec_half` plus a few mm from them."""
    hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
    out = []
    for k in range(n):
        sx, sy = (1, 1, -1, -1)[k % 4], (1, -1, 1, -1)[k % 4]
        gap = spec_half + 0.004 + 0.012 * (k % 4)
        out.append(("corner", (sx * (hx - gap), sy * (hy - gap))))
        out.append(("wall", (sx * (hx - gap), sy * 0.1 * (k % 3))))
    return out


def summarise(rows: list[dict]) -> dict:
    summary = {}
    for arm in ARMS:
        for mode in MODES:
            for name in OBJECTS:
                for kind in PLACES:
                    sel = [r for r in rows if (r["arm"], r["mode"], r["object"], r["place"]) == (arm, mode, name, kind)]
                    if not sel:
                        continue
                    pushed = [r for r in sel if r["push"] is not None and not r.get("left_bin")]
                    summary[f"{arm}/{mode}/{name}/{kind}"] = {
                        "placed": len(sel),
                        "graspable_before": sum(bool(r["graspable_before"]) for r in sel),
                        "pushed": sum(r["push"] is not None for r in sel),
                        "presses": sum(bool(r["push"]["press"]) for r in sel if r["push"] is not None),
                        "graspable_after": sum(bool(r.get("graspable_after")) for r in pushed),
                        "moved_m": round(float(sum(r.get("moved_m", 0.0) for r in pushed) / max(len(pushed), 1)), 4),
                        "farther_from_one_wall": sum(bool(r.get("farther_from_one")) for r in pushed),
                        "farther_from_both": sum(bool(r.get("farther_from_both")) for r in pushed),
                        "collided": sum(bool(r["push"]["collided"]) for r in pushed),
                        "left_bin": sum(bool(r.get("left_bin")) for r in sel),
                    }
    return summary


def totals(rows: list[dict]) -> dict:
    """Per arm and mode, over the placements that were not graspable before (what needs a push)."""
    out = {}
    for arm in ARMS:
        for mode in MODES:
            sel = [r for r in rows if r["arm"] == arm and r["mode"] == mode and not r["graspable_before"]
                   and r["object"] != "cracker_box"]
            pushed = [r for r in sel if r["push"] is not None]
            out[f"{arm}/{mode}"] = {"needing": len(sel), "pushed": len(pushed),
                                    "presses": sum(bool(r["push"]["press"]) for r in pushed),
                                    "graspable_after": sum(bool(r.get("graspable_after")) for r in pushed),
                                    "collided": sum(bool(r["push"]["collided"]) for r in pushed),
                                    "left_bin": sum(bool(r.get("left_bin")) for r in sel)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=4, help="placements per object and kind")
    ap.add_argument("--gripper", default="omni4")
    args = ap.parse_args()
    rows, start = [], time.perf_counter()
    for arm in ARMS:
        cfg, world, tool = open_cell(args.gripper, exact=arm == "exact")
        try:
            for name in OBJECTS:
                spec = next(s for s in world.specs if s.name == name)
                half = max(spec.half_extents()[:2]) if hasattr(spec, "half_extents") else 0.04
                for k, (kind, xy) in enumerate(placements(cfg, name, half, args.trials)):
                    for mode, kinds in MODES.items():
                        row = trial(cfg, world, tool, GeometricPush(cfg.policy, kinds), name, xy, seed=k)
                        row.update(place=kind, mode=mode, arm=arm)
                        rows.append(row)
        finally:
            world.close()
    summary, total = summarise(rows), totals(rows)
    print(f"{'arm/mode/object/place':44} placed grasp0 pushed press grasp1 moved far1 far2 coll left")
    for key, s in summary.items():
        print(f"{key:44} {s['placed']:6} {s['graspable_before']:6} {s['pushed']:6} {s['presses']:5} {s['graspable_after']:6} "
              f"{s['moved_m']:5.3f} {s['farther_from_one_wall']:4} {s['farther_from_both']:4} {s['collided']:4} {s['left_bin']:4}")
    print("totals over the placements not graspable before (cracker box left out: nothing helps it)")
    for key, s in total.items():
        print(f"{key:16} {s}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"gripper": args.gripper, "arms": list(ARMS), "modes": list(MODES),
                               "wall_s": round(time.perf_counter() - start, 1), "totals": total,
                               "summary": summary, "trials": rows}, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
