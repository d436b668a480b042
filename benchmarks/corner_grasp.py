"""How often a corner grasp (policies/corner_grasp.py) lifts a flat cracker box in the pybullet cell,
against the chord it closes across: single boxes lying flat in the open, against a wall and in a
corner of the pick bin, at seeded yaws; the rule's best corner grasp is executed as the cycle does
(the tool target from the depth frame, the arm's default execution error, the grip, the lift), and
what the lift carried is read from the simulator. Figures, not asserts: they choose
`[policy] corner_chord_m` (not the clutter scenes).

    nice -n 5 .venv/bin/python benchmarks/corner_grasp.py [--trials N] [--chords 0.08 0.11 0.13]

Prints a table and writes benchmarks/results/corner_grasp.json.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time
from pathlib import Path

import pybullet as p

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from support import sim_config, write_json  # noqa: E402

from adapters.core.stats import wilson  # noqa: E402
from adapters.pybullet.grippers import PybulletGripper  # noqa: E402
from adapters.pybullet.world import PybulletWorld  # noqa: E402

from policies.base import tool_target  # noqa: E402
from policies.corner_grasp import CornerGrasps  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "corner_grasp.json"
PLACES = ("open", "wall", "corner")
HALF_FOOTPRINT_M = (0.079, 0.105)   # the cracker box lying flat (158 x 210 mm, catalogue ycb_l2)

def placement(cfg, place: str, rng: random.Random) -> tuple[tuple[float, float], float]:
    """A centre and yaw for `place`: the box's side 4-16 mm from the wall(s) it is placed at."""
    hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
    yaw = rng.uniform(-0.15, 0.15)
    gap = rng.uniform(0.004, 0.016)
    sx, sy = rng.choice((-1, 1)), rng.choice((-1, 1))
    if place == "open":
        return (rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08)), rng.uniform(0, math.pi)
    x = sx * (hx - HALF_FOOTPRINT_M[0] - gap - 0.012)   # a tilted box reaches ~12 mm further
    if place == "wall":
        return (x, rng.uniform(-0.1, 0.1)), yaw
    return (x, sy * (hy - HALF_FOOTPRINT_M[1] - gap - 0.012)), yaw

def lay_flat(world, spec, xy, yaw: float) -> None:
    """The box on its broad side (the catalogue's 60 mm axis up: turned a quarter about x), at rest."""
    scene = world.scene
    body = scene.factory.create(spec, (xy[0], xy[1], 0.032),
                                p.getQuaternionFromEuler([math.pi / 2, 0.0, yaw]))
    scene.objects[body] = spec
    scene.settle(1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12, help="boxes per place and chord")
    ap.add_argument("--chords", type=float, nargs="+", default=[0.08, 0.11, 0.13])
    ap.add_argument("--places", nargs="+", choices=PLACES, default=list(PLACES))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    # the default job's camera (the simulated D435 at 1280 x 720)
    cfg = sim_config("omni4", "ycb_l1+ycb_l2", policy_type="heuristic", camera={"width": 1280, "height": 720})
    world = PybulletWorld(cfg.world, cfg.context)
    world.open()
    tool = PybulletGripper(cfg.gripper, world, "omni4")
    world.mount(tool)
    spec = next(s for s in world.specs if s.name == "cracker_box")
    rows, start, n, done = [], time.perf_counter(), len(args.chords) * len(PLACES) * args.trials, 0
    for chord in args.chords:
        rule = CornerGrasps(cfg.policy.model_copy(update={"corner_chord_m": chord}))
        for place in args.places:
            rng = random.Random(f"{args.seed}/{place}")   # the same boxes for every chord
            for k in range(args.trials):
                world.scene.clear_objects()
                world.home()
                world.tool.reseed(args.seed * 1000 + k)
                xy, yaw = placement(cfg, place, rng)
                lay_flat(world, spec, xy, yaw)
                obs = world.capture()
                grasps = rule.grasps(obs)
                row = {"chord_m": chord, "place": place, "k": k, "xy": [round(c, 4) for c in xy],
                       "yaw": round(yaw, 3), "candidates": len(grasps)}
                if grasps:
                    motion = world.approach(tool_target(grasps[0], obs))
                    if motion.collided:
                        row["outcome"] = "collision"
                    else:
                        tool.grip(tool.profile.default_force_n)
                        world.lift()
                        row["outcome"] = "held" if world.truth().get("held") else "not_held"
                    tool.release()
                else:
                    row["outcome"] = "no_candidate"
                rows.append(row)
                done += 1
                rate = done / (time.perf_counter() - start)
                print(f"[{done}/{n}, {rate * 60:.0f} boxes/min, ETA {(n - done) / rate:.0f} s] chord {chord * 1000:.0f} mm "
                      f"{place:6s} {row['outcome']}", flush=True)
    world.close()
    summary = {}
    print(f"\n{'chord':>6s} {'place':7s} {'held':>6s} {'95% CI':>16s} {'collided':>8s} {'none':>5s}")
    for chord in args.chords:
        for place in (*args.places, "all"):
            sel = [r for r in rows if r["chord_m"] == chord and (place == "all" or r["place"] == place)]
            held = sum(r["outcome"] == "held" for r in sel)
            lo, hi = wilson(held, len(sel))
            summary[f"{chord}/{place}"] = {"boxes": len(sel), "held": held, "ci95": [round(lo, 3), round(hi, 3)],
                                           "collision": sum(r["outcome"] == "collision" for r in sel),
                                           "no_candidate": sum(r["outcome"] == "no_candidate" for r in sel)}
            s = summary[f"{chord}/{place}"]
            print(f"{chord * 1000:4.0f}mm {place:7s} {held:3d}/{len(sel):<3d} [{100 * lo:5.1f}, {100 * hi:5.1f}] "
                  f"{s['collision']:8d} {s['no_candidate']:5d}")
    write_json(OUT, {"benchmark": "corner_grasp", "trials": args.trials, "chords": args.chords, "seed": args.seed,
                     "summary": summary, "rows": rows})
    print(f"wrote {OUT}")

if __name__ == "__main__":
    main()
