"""The simulated cell's push: the closed fingers of each gripper push a box about as far as they
travel; a push into a bin wall and a descent onto an object are stopped by force; the duration counts
the free moves; the same seed gives the same push; nothing stays frozen and the count stays right."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("pybullet")

from adapters.base import Pusher  # noqa: E402
from adapters.core.motion import move_time  # noqa: E402
from adapters.core.values import PushTarget  # noqa: E402
from adapters.pybullet.config import EXACT_ARM  # noqa: E402
from adapters.pybullet.grippers import PybulletGripper  # noqa: E402
from adapters.pybullet.world import PybulletWorld  # noqa: E402
from tests.sim_support import sim_config  # noqa: E402

pytestmark = pytest.mark.sim

BOX = "potted_meat_can"      # 97 x 50 x 82 mm, 0.37 kg
BOX_HALF_X = 0.0485
PUSH_Z = 0.02


@pytest.fixture(scope="module")
def cells():
    """One world per gripper with the arm exact, reused across the module."""
    made = {}

    def get(name: str):
        if name not in made:
            cfg = sim_config(name, "ycb_l1+ycb_l2", world=EXACT_ARM)
            world = PybulletWorld(cfg.world, cfg.context)
            world.open()
            gripper = PybulletGripper(cfg.gripper, world, name)
            world.mount(gripper)
            made[name] = (cfg, world, gripper)
        cfg, world, gripper = made[name]
        world.scene.clear_objects()
        world.home()
        gripper.grip(gripper.profile.default_force_n)   # as the cycle does before it pushes
        return cfg, world, gripper

    yield get
    for _, world, _ in made.values():
        world.close()


def _box(world, xy=(0.0, 0.0)):
    spec = next(s for s in world.specs if s.name == BOX)
    world.place_object(spec, xy)
    return world.poses()[0]


def _leading_half(gripper) -> float:
    """How far the closed fingers reach ahead of their centre along a push (the jaws close across it)."""
    g = gripper.geom
    return (max(g.finger_offsets) - min(g.finger_offsets) + g.finger_width) / 2


def test_the_simulated_world_is_a_pusher():
    assert issubclass(PybulletWorld, Pusher)


@pytest.mark.parametrize("gripper_name", ["rg6", "omni2", "omni4"])
def test_closed_fingers_push_a_box_about_as_far_as_they_travel(cells, gripper_name):
    cfg, world, gripper = cells(gripper_name)
    assert gripper.width() < 0.01                         # closed
    x0, y0, _ = _box(world)
    start = x0 - BOX_HALF_X - _leading_half(gripper) - 0.003   # touching it, 3 mm short
    motion = world.push(PushTarget(start, y0, PUSH_Z, 0.0, 0.10))
    (x1, y1, _), = world.poses()
    truth = world.truth()
    assert not motion.collided
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.10, abs=0.02)
    assert abs(y1 - y0) < 0.01                           # along the push, not aside
    assert [m["name"] for m in truth["moved"]] == [BOX]
    assert truth["moved"][0]["moved_m"] == pytest.approx(math.hypot(x1 - x0, y1 - y0), abs=1e-3)
    assert truth["pushed_m"] == pytest.approx(0.10) and truth["stopped_by"] is None
    assert truth["left_bin"] == [] and not truth["left_pick_bin"] and truth["execution_error"] == [0.0] * 4
    # the fingers stay as the cycle left them, the tool is home, the box is still to pick
    assert gripper.width() < 0.01
    assert world.tool.pos == world.tool.home_tip()
    assert world.objects_left() == 1 and world.scene._frozen == {}
    gripper.release()                                    # what the reset does after a push
    world.home()
    assert gripper.width() == pytest.approx(gripper.profile.stroke_m, abs=0.005)
    assert world.objects_left() == 1


@pytest.mark.parametrize("gripper_name", ["rg6", "omni4"])
def test_a_push_into_the_bin_wall_stops_on_force_before_its_length(cells, gripper_name):
    cfg, world, gripper = cells(gripper_name)
    wall_x = cfg.world.bin_x_m / 2
    start = wall_x - 0.10
    motion = world.push(PushTarget(start, 0.1, PUSH_Z, 0.0, 0.15))
    truth = world.truth()
    assert motion.collided
    assert motion.peak_force_n > cfg.world.push_force_limit_n
    assert truth["stopped_by"] == "push" and truth["collision_force_n"] > cfg.world.push_force_limit_n
    # stopped where the leading finger meets the wall (soft skin gives a little), short of the length
    assert truth["pushed_m"] < 0.15
    assert truth["stopped_at"][0] == pytest.approx(wall_x - _leading_half(gripper), abs=0.015)
    assert world.tool.pos == world.tool.home_tip()


@pytest.mark.parametrize("gripper_name", ["rg6", "omni4"])
def test_a_push_whose_descent_lands_on_an_object_is_a_collision(cells, gripper_name):
    # the closed fingers come down 2 cm above the floor right on the 82 mm box: the rigid fingers
    # stop the arm at once, the soft ones buckle until they are solid, then stop it
    cfg, world, gripper = cells(gripper_name)
    x0, y0, _ = _box(world)
    motion = world.push(PushTarget(x0, y0, PUSH_Z, math.pi / 2, 0.10))
    truth = world.truth()
    assert motion.collided and truth["stopped_by"] == "descent"
    assert truth["collision_force_n"] > cfg.world.collision_force_n
    assert truth["pushed_m"] == 0.0
    (x1, y1, _), = world.poses()
    assert math.hypot(x1 - x0, y1 - y0) < 0.01
    assert world.tool.pos == world.tool.home_tip()


def test_the_duration_counts_the_free_moves_the_descent_and_the_push(cells):
    cfg, world, gripper = cells("rg6")
    w = cfg.world
    target = PushTarget(-0.1, -0.1, PUSH_Z, 0.0, 0.10)
    motion = world.push(target)
    assert not motion.collided
    home = world.tool.home_tip()
    above = (target.x_m, target.y_m, max(PUSH_Z + 0.10, w.bin_wall_m + 0.10))
    free = (move_time(home, above, w.tool_speed_m_s, w.tool_accel_m_s2)
            + move_time(above, home, w.tool_speed_m_s, w.tool_accel_m_s2)
            + move_time(target.end + (PUSH_Z,), target.end + (above[2],), w.tool_speed_m_s, w.tool_accel_m_s2))
    descent = (above[2] - PUSH_Z) / w.descent_speed_m_s
    stroke = target.length_m / w.push_speed_m_s
    assert motion.duration_s > free + descent + stroke
    assert motion.duration_s < free + descent + stroke + 1.0     # the trailing steps and the ramps


def _seeded_push(seed: int):
    cfg = sim_config("omni4", "ycb_l1+ycb_l2", task={"num_objects": 5})   # the arm's error on
    with PybulletWorld(cfg.world, cfg.context) as world:
        gripper = PybulletGripper(cfg.gripper, world, "omni4")
        world.mount(gripper)
        world.new_scene(seed)
        gripper.grip(gripper.profile.default_force_n)
        motion = world.push(PushTarget(-0.15, -0.05, PUSH_Z, 0.4, 0.12))
        truth = world.truth()
        truth.pop("camera", None)
        return motion, truth, world.poses(), world.objects_left(), dict(world.scene._frozen)


def test_the_same_seed_gives_the_same_push():
    first, second = _seeded_push(3), _seeded_push(3)
    assert first == second
    motion, truth, _, left, frozen = first
    assert truth["execution_error"][:3] != [0.0, 0.0, 0.0] and truth["execution_error"][3] == 0.0
    assert left == 5 - len(truth["left_bin"])
    assert frozen == {}                                  # everything is simulated again after a push
    assert _seeded_push(4)[1]["execution_error"] != truth["execution_error"]


def _wall_gaps(cfg, xy) -> tuple[float, float]:
    hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
    return hx - abs(xy[0]), hy - abs(xy[1])


@pytest.mark.parametrize("corner", [(1, 1), (-1, -1)])
def test_a_press_push_drags_an_apple_out_of_a_corner(cells, corner):
    # an apple 4.5 cm from two walls: no start for a plain push fits between it and the walls; the
    # closed fingertips come down on its top and drag it 10 cm along the diagonal away from both
    cfg, world, gripper = cells("omni4")
    sx, sy = corner
    hx, hy = cfg.world.bin_x_m / 2, cfg.world.bin_y_m / 2
    spec = next(s for s in world.specs if s.name == "apple")
    world.place_object(spec, (sx * (hx - 0.045), sy * (hy - 0.045)))
    world.scene.settle(0.5, still_m_s=0.03)
    (x0, y0, _), = world.poses()
    motion = world.push(PushTarget(x0, y0, cfg.world.floor_clearance_m, math.atan2(-sy, -sx), 0.10, press=True))
    truth = world.truth()
    (x1, y1, _), = world.poses()
    before, after = _wall_gaps(cfg, (x0, y0)), _wall_gaps(cfg, (x1, y1))
    assert not motion.collided and truth["press"] and truth["stopped_by"] is None
    assert truth["press_force_n"] > cfg.world.press_force_n
    assert truth["pressed_at_z_m"] > 0.03                    # on its top, not on the floor
    assert truth["start"][2] == pytest.approx(truth["pressed_at_z_m"] - cfg.world.press_depth_m, abs=1e-3)
    assert all(a > b + 0.025 for a, b in zip(after, before)), (before, after)
    assert world.tool.pos == world.tool.home_tip() and world.scene._frozen == {}
    assert world.objects_left() == 1


def test_a_press_push_with_nothing_under_its_start_moves_nothing(cells):
    cfg, world, gripper = cells("omni4")
    x0, y0, _ = _box(world, (0.15, 0.1))
    motion = world.push(PushTarget(-0.1, -0.1, cfg.world.floor_clearance_m, math.pi, 0.10, press=True))
    truth = world.truth()
    assert not motion.collided and truth["moved"] == [] and truth["pressed_at_z_m"] is None
    assert truth["start"][2] == pytest.approx(cfg.world.floor_clearance_m)   # along the floor
    assert truth["pushed_m"] == pytest.approx(0.10)
