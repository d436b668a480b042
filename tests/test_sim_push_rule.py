"""The push rule in the pybullet cell: a tennis ball near a corner of the pick bin (no closing
direction lands both open fingers inside) is pushed by the rule's push and ends farther from both
walls, where a grasp takes it. benchmarks/push_rule.py measures the rates."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("pybullet")

from adapters.pybullet.config import EXACT_ARM  # noqa: E402
from adapters.pybullet.grippers import PybulletGripper  # noqa: E402
from adapters.pybullet.world import PybulletWorld  # noqa: E402
from policies.base import push_target  # noqa: E402
from policies.push import GeometricPush  # noqa: E402
from tests.sim_support import sim_config  # noqa: E402

pytestmark = pytest.mark.sim


def test_a_ball_near_a_corner_is_pushed_farther_from_both_walls():
    cfg = sim_config("omni4", "ycb_l1", policy_type="heuristic", world=EXACT_ARM)
    world = PybulletWorld(cfg.world, cfg.context)
    try:
        world.open()
        gripper = PybulletGripper(cfg.gripper, world, "omni4")
        world.mount(gripper)
        hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
        spec = next(s for s in world.specs if s.name == "tennis_ball")
        world.place_object(spec, (-(hx - 0.061), hy - 0.061))        # 28 mm from each wall
        (x0, y0, _), = world.poses()
        obs = world.capture()
        push = GeometricPush(cfg.policy).choose(obs)
        assert push is not None and push.reason == "corner"
        gripper.grip(gripper.profile.default_force_n)                 # as the cycle does before it pushes
        world.push(push_target(push, obs))
        (x1, y1, _), = world.poses()
        assert hx - abs(x1) > hx - abs(x0) + 0.005 and hy - abs(y1) > hy - abs(y0) + 0.005
        assert math.hypot(x1 - x0, y1 - y0) > 0.03
    finally:
        world.close()
