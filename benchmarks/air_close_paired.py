"""What the blocked-jaw rule of the simulated close changes, grasp by grasp: in clutter trials of a
policy, at every close where a finger already touches what lies ahead of it (the rule: that jaw skips
the jump across the air and closes stepped, adapters/pybullet/grippers.py), the physics state is saved,
the close is made as it was before the rule (every jaw jumps to 8 mm short of what its rays see), the
state is put back and the close is made as it is now; the trial goes on with the second. Paired: the
same grasp, the same state, both closes. Figures, not asserts.

    nice -n 5 .venv/bin/python benchmarks/air_close_paired.py --set policy.threads=1
    nice -n 5 .venv/bin/python benchmarks/air_close_paired.py --set policy.threads=1 --set policy.min_score=0 \\
        --set policy.fit_check=false --set policy.centre_grasps=false --set policy.push=false

Prints the counts (closes, those with a blocked jaw, those whose width or has-object differs, those
ending with a finger more than 1 cm inside an object each way); writes benchmarks/results/air_close_paired.json
(or --out).
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pybullet as p
from support import scene_trial_args, scene_trials  # noqa: E402

import adapters.pybullet.grippers as grippers  # noqa: E402
from controller.jobs.logs import configure  # noqa: E402

DEEP_M = 0.01   # a finger this far inside an object is through its surface, not pressing on it


def probe(stats: Counter) -> None:
    gripper_class = grippers.PybulletGripper
    grip, blocked_jaws = gripper_class.grip, gripper_class._blocked_jaws

    def deep(gripper) -> bool:
        objects = gripper.world.scene.objects
        return any(pt[8] < -DEEP_M for pt in p.getContactPoints(bodyA=gripper.body, physicsClientId=gripper.client)
                   if pt[2] in objects)

    def paired_grip(self, force_n):
        _, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        stats["closes"] += 1
        if not any(blocked_jaws(self, np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3))):
            return grip(self, force_n)
        stats["a_jaw_blocked"] += 1
        state = p.saveState(physicsClientId=self.client)
        self._blocked_jaws = lambda rot: [False] * len(self.jaws)      # the close before the rule
        before = grip(self, force_n)
        deep_before = deep(self)
        del self._blocked_jaws
        p.restoreState(state, physicsClientId=self.client)
        p.removeState(state, physicsClientId=self.client)
        now = grip(self, force_n)
        stats["finger_inside_before"] += deep_before
        stats["finger_inside_now"] += deep(self)
        stats["width_differs_by_1cm"] += abs(before.width_m - now.width_m) > 0.01
        stats["has_object_differs"] += before.has_object != now.has_object
        return now

    gripper_class.grip = paired_grip


def main() -> None:
    args = scene_trial_args(__doc__, "air_close_paired.json")
    configure("console", "error")
    stats: Counter = Counter()
    probe(stats)
    for _ in scene_trials(args.policy, args.seeds, args.trials, args.overrides):
        print(f"  {dict(stats)}", flush=True)
    args.out.write_text(json.dumps({"benchmark": "air_close_paired", "policy": args.policy, "seeds": args.seeds,
                               "trials": args.trials, "overrides": args.overrides, **stats}, indent=1) + "\n",
                   encoding="utf-8")
    print(dict(stats))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
