"""What a guide aims at in a guided collection: for each attempt of a guided preset, the object under
the grasp point (the simulator's footprints at the moment the grasp was planned), whether the mounted
fingers can close across it at all, the grasp's offset from its centre and its angle against the
object's narrow side, and the outcome. Written for issue 23's question why the paper's Rigid-Soft
guide collects worse than random grasps here.

    .venv/bin/python benchmarks/guide_targets.py --guide fcn --set policy.model=models/rigidsoft-1k-fast.safetensors \
        --set policy.threads=1 --set policy.min_score=0 --scenes 3
    .venv/bin/python benchmarks/guide_targets.py --guide random --scenes 3
    .venv/bin/python benchmarks/guide_targets.py --guide heuristic --scenes 3

Prints a table per target object and writes benchmarks/results/guide_targets_<guide>.json.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter, defaultdict

from support import RESULTS  # noqa: E402

from controller.config.compose import load_config  # noqa: E402
from controller.cycle.cell import Cell  # noqa: E402
from controller.cycle.listener import CycleListener  # noqa: E402
from controller.cycle.runner import Runner  # noqa: E402
from controller.jobs.collect import preset_path  # noqa: E402
from controller.jobs.logs import configure  # noqa: E402
from leftovers import MARGIN_M  # noqa: E402  (the truth policy's margin, as leftovers.py judges `too_wide`)


def target_of(objects, u: float, v: float, camera, depth_m: float):
    """The object whose visible footprint (an oriented rectangle) holds pixel (u, v); None: floor."""
    best, best_d = None, math.inf
    for obj in objects:
        px = camera.metres_to_pixels(1.0, depth_m - obj.top_z_m)
        du, dv = u - obj.u, v - obj.v
        c, s = math.cos(obj.angle), math.sin(obj.angle)
        along_short, along_long = abs(du * c + dv * s), abs(-du * s + dv * c)
        if along_short <= obj.short_m * px / 2 and along_long <= obj.long_m * px / 2:
            d = math.hypot(du, dv)
            if d < best_d:
                best, best_d = obj, d
    return best


class GuideRecorder(CycleListener):
    def __init__(self, cell: Cell):
        self.cell, self.rows, self._pending = cell, [], None

    def on_plan(self, view, plan) -> None:
        if plan.chosen is None:
            return
        g, obs = plan.chosen.grasp, plan.observation
        objects = self.cell.world.scene_truth()
        table_depth = self.cell.cfg.camera.height_m
        obj = target_of(objects, g.u, g.v, obs.camera, table_depth)
        stroke = self.cell.gripper.profile.stroke_m
        row = {"u_px": round(g.u, 1), "v_px": round(g.v, 1), "rank": plan.chosen.rank, "score": round(float(g.score), 3),
               "target": obj.name if obj else "floor", "z_m": round(plan.chosen.target.z_m, 4)}
        if obj:
            px = obs.camera.metres_to_pixels(1.0, table_depth - obj.top_z_m)
            diff = (g.angle - obj.angle) % math.pi
            row.update(fits=obj.short_m + 2 * MARGIN_M <= stroke,
                       offset_mm=round(math.hypot(g.u - obj.u, g.v - obj.v) / px * 1000, 1),
                       angle_off_deg=round(math.degrees(min(diff, math.pi - diff)), 1),
                       short_mm=round(obj.short_m * 1000), top_mm=round(obj.top_z_m * 1000))
        self._pending = row

    def on_attempt(self, view, attempt) -> None:
        if self._pending is not None:
            self._pending["outcome"] = attempt.outcome.value
            self.rows.append(self._pending)
            self._pending = None


def summarise(rows):
    by = defaultdict(Counter)
    for r in rows:
        by[r["target"]][r["outcome"]] += 1
    return {name: dict(c) for name, c in sorted(by.items(), key=lambda kv: -sum(kv[1].values()))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="4Finger-SoftRigid-2.5K-Guided")
    ap.add_argument("--guide", default="fcn", help="policy.type of the guide")
    ap.add_argument("--scenes", type=int, default=3, help="scenes of the preset's [task] attempts each")
    ap.add_argument("--seed", type=int, default=2, help="cell.seed (the preset's own is 2)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--tag", default="", help="suffix of the results file")
    args = ap.parse_args()
    configure("console", "error")
    cfg = load_config(preset_path(args.preset), [f"policy.type={args.guide}", f"cell.seed={args.seed}",
                                                 "bus.enabled=false", "policy.push=false", *args.overrides])
    start = time.perf_counter()
    with Cell(cfg) as cell:
        recorder = GuideRecorder(cell)
        runner = Runner(cell, listeners=[recorder])
        runner.run(trials=args.scenes)
    rows = recorder.rows
    elapsed = time.perf_counter() - start
    table = summarise(rows)
    n = len(rows)
    ok = sum(r["outcome"] == "success" for r in rows)
    print(f"{args.guide}: {n} attempts, {ok} successes ({ok / max(n, 1):.1%}), {elapsed:.0f} s")
    print(f"{'target':22s} {'n':>4s} {'share':>6s} {'success':>8s}  outcomes")
    for name, c in table.items():
        m = sum(c.values())
        print(f"{name:22s} {m:4d} {m / n:6.1%} {c.get('success', 0) / m:8.1%}  {c}")
    on = [r for r in rows if r["target"] != "floor"]
    unfit = [r for r in on if not r["fits"]]
    print(f"on an object the fingers cannot close across: {len(unfit)} of {n} ({len(unfit) / max(n, 1):.1%})")
    if on:
        offs = sorted(r["offset_mm"] for r in on)
        angs = sorted(r["angle_off_deg"] for r in on)
        print(f"offset from the object's centre: median {offs[len(offs) // 2]} mm; angle off the narrow side: "
              f"median {angs[len(angs) // 2]} deg")
    tag = args.tag or args.guide
    out = RESULTS / f"guide_targets_{tag}.json"
    doc = {"benchmark": "guide_targets", "preset": args.preset, "guide": args.guide, "seed": args.seed,
           "scenes": args.scenes, "overrides": args.overrides, "attempts": n, "successes": ok,
           "unfit_targets": len(unfit), "by_target": table, "rows": rows}
    out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {out.relative_to(RESULTS.parent.parent)}")


if __name__ == "__main__":
    main()
