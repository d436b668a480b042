"""What a clutter trial leaves in the bin, and why no grasp took it: for each trial of a policy on
seeded scenes, the objects left when it ended, each with the simulator's own view of it (its
footprint's narrow side against the mounted fingers' stroke, its distance to the walls against half
the open span, how much of it is seen).

    .venv/bin/python benchmarks/leftovers.py --policy truth --seeds 9000 --trials 20
    .venv/bin/python benchmarks/leftovers.py --policy fcn --set policy.threads=1 --seeds 9000 --trials 20

Prints a line per object left and a tally by cause; writes benchmarks/results/leftovers_<policy>_<first seed>.json
(or --out).
Causes, first that applies: `too_wide` (its narrowest visible side plus the truth policy's margin is
wider than the stroke: no top-down grasp fits), `corner` / `wall` (its centre within half the open
span of two walls / one), `covered` (under half of it seen), `other`.
"""

from __future__ import annotations

import json
from collections import Counter

from support import scene_trial_args, scene_trials  # noqa: E402

from controller.jobs.logs import configure  # noqa: E402

MARGIN_M = 0.01   # the truth policy's margin_m: what fits has this to spare on each side


def cause(obj, stroke_m: float, region, half_span_px: float) -> str:
    if obj.short_m + 2 * MARGIN_M > stroke_m:
        return "too_wide"
    u0, v0, u1, v1 = region
    near = sum(d < half_span_px for d in (obj.u - u0, u1 - obj.u, obj.v - v0, v1 - obj.v))
    if near >= 2:
        return "corner"
    if near == 1:
        return "wall"
    return "covered" if obj.visible < 0.5 else "other"


def main() -> None:
    args = scene_trial_args(__doc__, "leftovers_{policy}_{seed}.json", policy="truth", seeds=(9000,), trials=20)
    configure("console", "error")
    rows, causes, ends = [], Counter(), Counter()
    for scene, cell, runner in scene_trials(args.policy, args.seeds, args.trials, args.overrides):
        end = runner.scoreboard.summaries[-1]["reason"]
        obs = cell.world.capture()
        stroke = cell.gripper.profile.stroke_m
        ends[end] += 1
        for obj in cell.world.scene_truth():
            c = cause(obj, stroke, obs.bin_region, obs.open_span_px / 2)
            causes[c] += 1
            rows.append({"scene_seed": scene, "end": end, "object": obj.name, "cause": c,
                         "short_m": round(obj.short_m, 4), "long_m": round(obj.long_m, 4),
                         "top_z_m": round(obj.top_z_m, 4), "visible": round(obj.visible, 3),
                         "u_px": round(obj.u, 1), "v_px": round(obj.v, 1)})
            print(f"scene {scene:6d} {end:14s} {obj.name:22s} {c:9s} narrow side {obj.short_m * 1000:5.0f} mm, "
                  f"seen {obj.visible:.2f}")
    doc = {"benchmark": "leftovers", "policy": args.policy, "seeds": args.seeds, "trials": args.trials,
           "overrides": args.overrides, "trial_ends": dict(ends), "causes": dict(causes), "objects": rows}
    args.out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print("ends:", dict(ends), "left by cause:", dict(causes))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
