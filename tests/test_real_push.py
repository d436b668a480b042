"""The real cell's push over the fake ur-rtde seam (tests/ur_rtde_fake.py): the poses and speeds it
sends (above the start, the guarded descent, the guarded push along the direction, up and home), the
force guard that stops it at a wall, a descent stopped on an object, a protective stop cleared on the
way home, and a push leaving the workspace box refused before anything moves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adapters.base import Pusher
from adapters.core.config import CameraConfig, CellContext
from adapters.core.errors import AdapterError
from adapters.core.values import PushTarget
from adapters.real.calibration import Calibration
from adapters.real.config import ArmConfig, RealWorldConfig
from adapters.real.ur5 import UR5Arm, tool_rotvec
from adapters.real.world import RealWorld
from tests.ur_rtde_fake import FakeRobot

CONTEXT = CellContext(seed=0, camera=CameraConfig(), objects="ycb_l1", num_objects=3)
TABLE_Z = -0.06            # the bin floor 6 cm below the base (a robot on a pedestal)

_OPEN: list[UR5Arm] = []


@pytest.fixture(autouse=True)
def _close_arms():
    yield
    while _OPEN:
        _OPEN.pop().close()


class _Unused:
    """Stands for the Compute Box and the camera, which a push does not use."""


def world_on(robot: FakeRobot, **arm) -> RealWorld:
    cfg = RealWorldConfig(arm=ArmConfig(**arm))
    ur5 = UR5Arm(cfg.arm, connect=robot.connect, clock=robot.clock, sleep=robot.sleep)
    _OPEN.append(ur5)
    ur5.open()
    world = RealWorld(cfg, CONTEXT, arm=ur5, rg6=_Unused(), camera=_Unused())
    world.calibration = Calibration(np.eye(4), 0.4, 1.0, "test", 20, table_z_m=TABLE_Z)
    return world


def moves(robot: FakeRobot) -> list[tuple]:
    return [c for c in robot.calls if c[0] == "moveL"]


def test_the_real_world_is_a_pusher():
    assert issubclass(RealWorld, Pusher)


@pytest.mark.parametrize("yaw, end_xy, jaws", [(0.0, (0.60, -0.30), math.pi / 2),
                                               (3 * math.pi / 2, (0.50, -0.40), 0.0),
                                               (math.pi * 0.75, (0.50 - 0.1 / math.sqrt(2), -0.30 + 0.1 / math.sqrt(2)), math.pi / 4)])
def test_a_push_goes_above_the_start_down_along_its_direction_then_up_and_home(yaw, end_xy, jaws):
    robot = FakeRobot()
    world = world_on(robot)
    a = world.cfg.arm
    motion = world.push(PushTarget(0.50, -0.30, 0.02, yaw, 0.10))
    z = TABLE_Z + 0.02
    rot = tool_rotvec(jaws)                          # the jaws close across the push
    sent = [(pose, speed) for _, pose, speed, _, _ in moves(robot)]
    assert [s for _, s in sent] == [a.speed_m_s, a.descent_speed_m_s, a.push_speed_m_s, a.speed_m_s, a.speed_m_s]
    above, start, end, up, home = (pose for pose, _ in sent)
    assert above == pytest.approx([0.50, -0.30, z + a.above_m, *rot])
    assert start == pytest.approx([0.50, -0.30, z, *rot])
    assert end == pytest.approx([*end_xy, z, *rot])
    assert up[:3] == pytest.approx([*end_xy, a.home[2]])   # straight up out of the pile first
    assert home == a.home and robot.pose == pytest.approx(a.home)
    assert not motion.collided and motion.duration_s > 0.10 / a.push_speed_m_s
    # the push is a guarded move: the force sensor zeroed before the descent and before the push
    kinds = [c[0] for c in robot.calls if c[0] in ("zeroFtSensor", "moveL")]
    assert kinds == ["moveL", "zeroFtSensor", "moveL", "zeroFtSensor", "moveL", "moveL", "moveL"]


def test_the_push_height_is_floored_at_the_floor_clearance():
    robot = FakeRobot()
    world = world_on(robot)
    world.push(PushTarget(0.50, -0.30, 0.0, 0.0, 0.05))
    assert moves(robot)[2][1][2] == pytest.approx(TABLE_Z + world.cfg.arm.floor_clearance_m)


def test_a_push_into_a_wall_is_stopped_by_the_force_guard_and_reported_as_collided():
    robot = FakeRobot()
    robot.wall_x_m = 0.55                               # 5 cm into a 10 cm push
    world = world_on(robot)
    a = world.cfg.arm
    motion = world.push(PushTarget(0.50, -0.30, 0.02, 0.0, 0.10))
    assert motion.collided and motion.peak_force_n > a.force_guard_n
    stop = robot.calls.index(("stopL", 10.0, False))
    # stopped where the wall's spring passes the guard (40 N at 4 kN/m: 1 cm in), within a poll, then up and home
    up = [c for c in robot.calls[stop:] if c[0] == "moveL"][0]
    assert up[1][0] == pytest.approx(0.55 + a.force_guard_n / robot.stiffness_n_m, abs=0.002)
    assert robot.pose == pytest.approx(a.home)


def test_a_descent_onto_an_object_is_a_collision_and_no_push_is_sent():
    robot = FakeRobot()
    robot.surface_z = TABLE_Z + 0.08                    # an 8 cm object under the start
    world = world_on(robot)
    motion = world.push(PushTarget(0.50, -0.30, 0.02, 0.0, 0.10))
    assert motion.collided
    assert not any(pose[0] == pytest.approx(0.60) for _, pose, *_ in moves(robot))
    assert robot.pose == pytest.approx(world.cfg.arm.home)


def test_a_protective_stop_in_the_descent_is_a_collision_and_the_way_home_clears_it():
    robot = FakeRobot()
    robot.protective_below_z = TABLE_Z + 0.05
    world = world_on(robot)
    motion = world.push(PushTarget(0.50, -0.30, 0.02, 0.0, 0.10))
    assert motion.collided
    names = [c[0] for c in robot.calls]
    assert "unlockProtectiveStop" in names and "reuploadScript" in names
    assert not any(pose[0] == pytest.approx(0.60) for _, pose, *_ in moves(robot))   # no push after it
    assert robot.pose == pytest.approx(world.cfg.arm.home)


@pytest.mark.parametrize("target", [PushTarget(0.80, -0.30, 0.02, 0.0, 0.10),       # ends past x = 0.85
                                    PushTarget(0.90, -0.30, 0.02, math.pi, 0.10),   # starts there
                                    PushTarget(0.50, 0.05, 0.02, math.pi / 2, 0.10),  # ends past y = 0.10
                                    PushTarget(0.50, -0.30, 0.70, 0.0, 0.10)])      # above it: z + above_m > 0.70
def test_a_push_leaving_the_workspace_box_is_refused_before_anything_moves(target):
    robot = FakeRobot()
    world = world_on(robot)
    with pytest.raises(AdapterError, match="outside the workspace box"):
        world.push(target)
    assert robot.motions() == []


def test_a_dry_run_push_is_checked_and_logged_and_sends_nothing():
    robot = FakeRobot()
    world = world_on(robot)
    world.arm.dry_run = True
    motion = world.push(PushTarget(0.50, -0.30, 0.02, 0.0, 0.10))
    assert robot.motions() == []
    assert [what for what, _, _ in world.arm.dry_moves] == ["moveL", "descent", "push", "moveL", "moveL"]
    assert not motion.collided and motion.duration_s > 0


def test_a_press_push_stops_on_the_object_sinks_and_drags_at_that_height():
    robot = FakeRobot()
    top = TABLE_Z + 0.06                                 # a 6 cm ball's top under the start
    robot.surface_z = top
    world = world_on(robot)
    a = world.cfg.arm
    motion = world.push(PushTarget(0.50, -0.30, 0.008, 0.0, 0.10, press=True))
    floor = TABLE_Z + a.floor_clearance_m
    rot = tool_rotvec(math.pi / 2)
    sent = [(pose, speed) for _, pose, speed, _, _ in moves(robot)]
    above, press, sink, drag, up, home = (pose for pose, _ in sent)
    assert [s for _, s in sent][:4] == [a.speed_m_s, a.descent_speed_m_s, a.push_speed_m_s, a.push_speed_m_s]
    assert press == pytest.approx([0.50, -0.30, floor, *rot])        # aimed at the floor clearance ...
    # ... stopped where the press force was felt (15 N at 4 kN/m: 3.75 mm in, within a poll), 3 mm lower
    felt = top - a.press_force_n / robot.stiffness_n_m
    assert sink[2] == pytest.approx(felt - a.press_depth_m, abs=0.001)
    assert drag == pytest.approx([0.60, -0.30, sink[2], *rot])
    assert not motion.collided and robot.pose == pytest.approx(a.home)
    assert motion.peak_force_n < a.force_guard_n


def test_a_press_push_with_nothing_under_it_pushes_along_the_floor():
    robot = FakeRobot()
    world = world_on(robot)
    a = world.cfg.arm
    motion = world.push(PushTarget(0.50, -0.30, 0.008, 0.0, 0.10, press=True))
    floor = TABLE_Z + a.floor_clearance_m
    above, press, drag, up, home = (pose for _, pose, *_ in moves(robot))
    assert press[:3] == pytest.approx([0.50, -0.30, floor]) and drag[:3] == pytest.approx([0.60, -0.30, floor])
    assert not motion.collided


def test_a_press_drag_that_jams_against_a_wall_is_stopped_by_the_force_guard():
    robot = FakeRobot()
    robot.wall_x_m = 0.55
    world = world_on(robot)
    motion = world.push(PushTarget(0.50, -0.30, 0.008, 0.0, 0.10, press=True))
    assert motion.collided and ("stopL", 10.0, False) in robot.calls
    assert robot.pose == pytest.approx(world.cfg.arm.home)


def test_a_press_push_with_tool_contact_stops_on_contact_and_drags_without_it():
    robot = FakeRobot()
    robot.polyscope = "5.11.1.108318"                    # an e-Series: tool_contact
    robot.surface_z = TABLE_Z + 0.06
    world = world_on(robot)
    motion = world.push(PushTarget(0.50, -0.30, 0.008, 0.0, 0.10, press=True))
    starts = [c for c in robot.calls if c[0] == "startContactDetection"]
    assert len(starts) == 1                              # the press descent only
    above, press, sink, drag, up, home = (pose for _, pose, *_ in moves(robot))
    assert sink[2] < TABLE_Z + 0.06 and drag[0] == pytest.approx(0.60)
    assert not motion.collided
