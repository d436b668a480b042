"""What the simulated lift's closed form changes, grasp by grasp: in clutter trials of a policy, at
every lift's carry decision (the first `[world] stepped_lift_m`, 5 cm, stepped; what rose half of it
and touches the fingers is carried), the physics state is saved, the rest of the 10 cm lift and the
hold are stepped as well (the lift's own speed profile), the carry is decided again with half the
whole lift, and the state is put back so the trial goes on as the world has it. Paired: the same grasp, the same state, both rules.
Figures, not asserts.

    nice -n 5 .venv/bin/python benchmarks/lift_paired.py --policy fcn --set policy.threads=1
    nice -n 5 .venv/bin/python benchmarks/lift_paired.py --policy truth

Prints the four cells of the agreement table and the objects whose carry flips; writes
benchmarks/results/lift_paired_<policy>.json.
"""

from __future__ import annotations

import json
from collections import Counter

import pybullet as p
from support import scene_trial_args, scene_trials  # noqa: E402

import adapters.pybullet.tool as tool_module  # noqa: E402
from adapters.core.motion import trapezoid  # noqa: E402
from controller.jobs.logs import configure  # noqa: E402


def probe(cells: Counter, flips: Counter):
    """A `Tool._lifted` that also decides the whole lift's carry from the same state."""
    original = tool_module.Tool._lifted

    def lifted(self, before, rise_m):
        carried = original(self, before, rise_m)
        w = self.wcfg
        # the rest of the lift's own profile (as Tool.lift steps its first part), from where it stopped
        profile = trapezoid(w.lift_m, w.tool_speed_m_s, w.tool_accel_m_s2, w.time_step_s)
        done = [dz for dz in profile if dz <= w.stepped_lift_m] or profile[:1]
        state = p.saveState(physicsClientId=self.client)
        x, y, z = self.pos
        for dz in profile[len(done):]:
            self.drive((x, y, z - done[-1] + dz))
            self.step(1)
        self.step(int(round(w.hold_s / w.time_step_s)))
        whole = set(original(self, before, 0.5 * w.lift_m))
        p.restoreState(state, physicsClientId=self.client)
        p.removeState(state, physicsClientId=self.client)
        cells[("carried" if carried else "none", "carried" if whole else "none")] += 1
        names = self.scene.objects
        for body in set(carried) ^ whole:
            flips[(names[body].name, "lost" if body in carried else "gained")] += 1
        return carried

    tool_module.Tool._lifted = lifted


def main() -> None:
    args = scene_trial_args(__doc__, "lift_paired_{policy}.json")
    configure("console", "error")
    cells, flips = Counter(), Counter()
    probe(cells, flips)
    for _ in scene_trials(args.policy, args.seeds, args.trials, args.overrides):
        print(f"  {dict(cells)}", flush=True)
    lifts = sum(cells.values())
    table = {f"5 cm {a} / whole {b}": cells[(a, b)] for a in ("carried", "none") for b in ("carried", "none")}
    net = (cells[("none", "carried")] - cells[("carried", "none")]) / max(lifts, 1)
    print(f"{lifts} lifts: " + ", ".join(f"{k} {v}" for k, v in table.items()) + f"; net {100 * net:+.1f} points")
    print("flips:", {f"{name} {way}": c for (name, way), c in sorted(flips.items())})
    args.out.write_text(json.dumps({"benchmark": "lift_paired", "policy": args.policy, "seeds": args.seeds,
                               "trials": args.trials, "overrides": args.overrides, "lifts": lifts, "table": table,
                               "net_points": round(100 * net, 2),
                               "flips": {f"{name} {way}": c for (name, way), c in sorted(flips.items())}},
                              indent=1) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
