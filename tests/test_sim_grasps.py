"""The simulated cell's physics: each gripper lifts a sphere and a box; soft fingers bend on a ball
and stay nearly straight on a flat face; a rigid approach into an object is stopped by force."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from adapters.core.values import ToolTarget  # noqa: E402
from adapters.pybullet.grippers import PybulletGripper  # noqa: E402
from adapters.pybullet.config import EXACT_ARM  # noqa: E402
from tests.sim_support import sim_config  # noqa: E402
from adapters.pybullet.world import PybulletWorld  # noqa: E402
from controller.cycle.verify import Verifier  # noqa: E402

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def cells():
    """One world per gripper, reused across the module (a world opens in ~50 ms)."""
    made = {}

    def get(name: str, exact: bool = False):
        """`exact`: no execution error, the fingers go exactly where they are sent."""
        if (name, exact) not in made:
            errors = EXACT_ARM if exact else {}
            cfg = sim_config(name, "ycb_l1+ycb_l2", world=errors)
            world = PybulletWorld(cfg.world, cfg.context)
            world.open()
            gripper = PybulletGripper(cfg.gripper, world, name)
            world.mount(gripper)
            made[name, exact] = (cfg, world, gripper)
        cfg, world, gripper = made[name, exact]
        world.scene.clear_objects()
        world.home()
        return cfg, world, gripper

    yield get
    for _, world, _ in made.values():
        world.close()


def _grasp(cfg, world, gripper, name: str, yaw: float = 0.0, below_top: float = 0.0):
    spec = next(s for s in world.specs if s.name == name)
    world.place_object(spec, (0.0, 0.0), yaw=0.0)
    obs = world.capture()
    u, v, _ = world.camera.table_to_pixel(0.0, 0.0, 0.0)
    top = cfg.camera.height_m - obs.depth_at(u, v, cfg.camera.height_m)
    before = world.verify_frame()
    motion = world.approach(ToolTarget(0.0, 0.0, top - below_top, yaw))
    grip = gripper.grip(gripper.profile.default_force_n)
    bend = gripper.tip_deflection()
    world.lift()
    verdict = Verifier(cfg.verify).decide(gripper.profile, gripper.width(), before, world.verify_frame())
    return motion, grip, bend, verdict, world.truth()


@pytest.mark.parametrize("gripper_name", ["rg6", "omni2", "omni4"])
@pytest.mark.parametrize("obj", ["baseball", "sugar_box"])
def test_each_gripper_lifts_a_sphere_and_a_box(cells, gripper_name, obj):
    # sent exactly, tips 45 mm below the top (the ball's equator): what is tested is that each can
    # hold it, not how often the arm's error or a pinch above the equator spoils it (calibration)
    cfg, world, gripper = cells(gripper_name, exact=True)
    motion, grip, _, verdict, truth = _grasp(cfg, world, gripper, obj, below_top=0.01)
    assert not motion.collided
    assert grip.has_object
    assert truth["held"] == [obj]
    assert verdict.ok, verdict


@pytest.mark.parametrize("gripper_name", ["omni2", "omni4"])
def test_soft_fingers_bend_on_a_ball_and_stay_nearly_straight_on_a_flat_face(cells, gripper_name):
    cfg, world, gripper = cells(gripper_name)
    _, _, on_ball, _, truth = _grasp(cfg, world, gripper, "softball")
    assert on_ball > 0.1
    assert truth["held"] == ["softball"]
    # the upright sugar box's 89 mm faces, met squarely along the whole finger (tips 95 mm below
    # its top): a face met at an angle (the arm's yaw error) bends the finger
    cfg, world, gripper = cells(gripper_name, exact=True)
    _, grip, on_face, _, truth = _grasp(cfg, world, gripper, "sugar_box", below_top=0.06)
    assert grip.has_object and truth["held"] == ["sugar_box"]
    assert on_face < 0.04 < on_ball / 2


@pytest.mark.parametrize("gripper_name", ["omni2", "omni4"])
def test_a_soft_finger_landing_on_an_object_buckles_where_a_rigid_one_stops_the_arm(cells, gripper_name):
    # one finger lands on the 82 mm can's top and is pushed 35 mm along its length (the insertion)
    for name, stops in (("rg6", True), (gripper_name, False)):
        cfg, world, gripper = cells(name, exact=True)
        spec = next(s for s in world.specs if s.name == "potted_meat_can")
        world.place_object(spec, (0.0, 0.0))
        top = 0.082
        half_open = gripper.profile.stroke_m / 2 + gripper.geom.thickness / 2
        motion = world.approach(ToolTarget(-half_open, 0.0, top, 0.0))
        assert motion.collided is stops, name
        if not stops:
            assert 10.0 < motion.peak_force_n < cfg.world.collision_force_n
            assert max(gripper.axial_compression()) > 0.02


def test_fingers_landing_across_a_box_wider_than_the_stroke_do_not_close_through_it(cells):
    """The cracker box lying flat (158 mm) under omni4's 150 mm stroke, closed across at its centre: a
    finger that came down against its side once jumped the air close from inside it (a ray that
    starts in a body does not see it) and ended 43 mm deep in the box, which the lift then carried.
    Now the jaw closes stepped from there: nothing is held and no finger is inside the box."""
    import math

    import pybullet as p

    cfg, world, gripper = cells("omni4", exact=True)
    spec = next(s for s in world.specs if s.name == "cracker_box")
    body = world.place_object(spec, (0.0, 0.0), roll=math.pi / 2)
    top = p.getAABB(body, physicsClientId=world.client)[1][2]
    motion = world.approach(ToolTarget(0.0, 0.0, top, 0.0))    # closing along x: across the 158 mm side
    gripper.grip(gripper.profile.default_force_n)
    inside = [pt[8] for pt in p.getContactPoints(bodyA=gripper.body, bodyB=body, physicsClientId=world.client)]
    world.lift()
    assert not motion.collided
    assert min(inside, default=0.0) > -0.01, min(inside)
    assert world.truth()["held"] == []


def test_rigid_fingers_do_not_bend(cells):
    cfg, world, gripper = cells("rg6")
    _, _, bend, _, _ = _grasp(cfg, world, gripper, "softball")
    assert bend == 0.0


def test_rigid_approach_into_an_object_stops_on_force(cells):
    cfg, world, gripper = cells("rg6")
    spec = next(s for s in world.specs if s.name == "potted_meat_can")
    world.place_object(spec, (0.0, 0.0))
    # jaws closing along x straddle 0.08 m either side: put one finger right on top of the can
    target = ToolTarget(0.085, 0.0, 0.0, 0.0)
    motion = world.approach(target)
    assert motion.collided
    assert motion.peak_force_n > cfg.world.collision_force_n
    assert world.truth()["collision_force_n"] > cfg.world.collision_force_n


def test_empty_close_is_labelled_empty(cells):
    cfg, world, gripper = cells("rg6")
    before = world.verify_frame()
    world.approach(ToolTarget(0.1, 0.05, 0.0, 0.3))
    grip = gripper.grip(40.0)
    world.lift()
    verdict = Verifier(cfg.verify).decide(gripper.profile, gripper.width(), before, world.verify_frame())
    assert not grip.has_object
    assert not verdict.ok
    assert world.truth()["holding"] is False


def test_hot_swap_keeps_the_world_and_place_removes_the_object():
    cfg = sim_config("rg6", "ycb_l1", world=EXACT_ARM)
    with PybulletWorld(cfg.world, cfg.context) as world:
        client = None
        for name in ("rg6", "omni4", "rg6"):
            gripper = PybulletGripper(cfg.gripper, world, name)
            world.mount(gripper)
            client = client or world.client
            assert world.client == client   # the same simulation throughout
            world.scene.clear_objects()
            _, grip, _, verdict, truth = _grasp(cfg, world, gripper, "baseball")
            assert verdict.ok and truth["held"] == ["baseball"]
            world.place("bin")
            assert world.objects_left() == 0 and world.object_names() == []
        assert len(world.tool.bodies) == 2   # rg6 was built once and reused


def test_place_takes_what_the_lift_carried_even_where_it_hangs_over_the_pick_bin(cells, monkeypatch):
    """Home is beside the pick bin; a box held 7.5 cm from its centre hangs over the bin's footprint
    there. Its contacts are those of the last physics step before the carry (in clutter: still
    touching a neighbour or the floor as it pivoted out), so `held` may not see it: place must take
    what the lift carried anyway, or the box hangs at home, counted as an object still to pick."""
    cfg, world, gripper = cells("omni4", exact=True)
    spec = next(s for s in world.specs if s.name == "cracker_box")
    world.place_object(spec, (0.0, 0.268), yaw=1.5708)
    obs = world.capture()
    u, v, _ = world.camera.table_to_pixel(0.0, 0.193, 0.0)
    top = cfg.camera.height_m - obs.depth_at(u, v, cfg.camera.height_m)
    world.approach(ToolTarget(0.0, 0.193, top, 0.0))
    gripper.grip(gripper.profile.default_force_n)
    world.lift()
    assert world.truth()["held"] == ["cracker_box"]
    (body,) = world.scene.objects
    assert world.scene.in_bin(body)          # at home, over the bin's footprint
    monkeypatch.setattr(world.tool, "held", lambda: [])   # the contacts as the pivot left them
    world.place("bin")
    assert world.object_names() == [] and world.objects_left() == 0


def test_a_fixed_pick_height_sends_the_fingertips_there(cells):
    cfg, world, gripper = cells("rg6", exact=True)
    world.approach(ToolTarget(0.0, 0.0, 0.03, 0.0, at_height=True))
    assert abs(world.tool.pos[2] - 0.03) < 1e-6        # no insertion below it
    world.home()
    world.approach(ToolTarget(0.0, 0.0, 0.0, 0.0))       # the seen floor: insertion, floored
    assert abs(world.tool.pos[2] - cfg.world.floor_clearance_m) < 1e-6
