"""The UR5 adapter behind its ur-rtde seam, filled by a fake with ur-rtde's own signatures and
return conventions (tests/ur_rtde_fake.py): limits, the force guard, a protective stop mid-descent
-> collision -> recovery, False returns, reconnects, the workspace box; and the real ur-rtde
refusing a host where nothing listens."""

from __future__ import annotations

import importlib
import inspect
import math
import re

import pytest

from adapters.core.errors import AdapterError
from adapters.core.motion import move_time
from adapters.real.config import ArmConfig
from adapters.real.ur5 import ArmStopped, UR5Arm, connect_ur_rtde, tool_rotvec
from tests import ur_rtde_fake
from tests.ur_rtde_fake import FakeRobot

HOME = [0.45, -0.30, 0.55, math.pi, 0.0, 0.0]
DOWN = tool_rotvec(0.0)


def arm_on(robot: FakeRobot, **cfg) -> UR5Arm:
    arm = UR5Arm(ArmConfig(**cfg), connect=robot.connect, clock=robot.clock, sleep=robot.sleep)
    arm.open()
    return arm


def moves(robot: FakeRobot) -> list[tuple]:
    return [c for c in robot.calls if c[0] == "moveL"]


# ---------------------------------------------------------------- the fake is ur-rtde's shape
def _documented(cls, name: str) -> list[tuple[str, str | None]]:
    """(parameter, default) of a pybind11 method as its docstring states it (the pose overload of moveL)."""
    doc = getattr(cls, name).__doc__
    lines = [line for line in doc.splitlines() if re.match(rf"(\d+\. )?{name}\(self", line)]
    line = next((ln for ln in lines if "pose" in ln), lines[0])
    params = re.search(r"\((.*)\) ->", line).group(1)
    out = []
    for part in re.split(r", (?=\w+:)", params)[1:]:
        name_, _, rest = part.partition(":")
        out.append((name_.strip(), rest.partition("=")[2].strip() or None))
    return out


@pytest.mark.parametrize("module, cls, methods", [
    ("rtde_control", "RTDEControlInterface", ["__init__", "moveL", "stopL", "zeroFtSensor", "getAsyncOperationProgress",
                                              "isConnected", "reconnect", "reuploadScript", "stopScript", "disconnect"]),
    ("rtde_receive", "RTDEReceiveInterface", ["__init__", "getActualTCPPose", "getActualTCPForce", "isProtectiveStopped",
                                              "isEmergencyStopped", "getSafetyMode", "isConnected", "reconnect", "disconnect"]),
    ("dashboard_client", "DashboardClient", ["__init__", "connect", "closeSafetyPopup", "unlockProtectiveStop", "disconnect"]),
])
def test_the_fake_has_ur_rtdes_signatures(module, cls, methods):
    real = getattr(importlib.import_module(module), cls)
    fake = getattr(ur_rtde_fake, cls)
    for name in methods:
        documented = _documented(real, name)
        ours = [(p.name, None if p.default is inspect.Parameter.empty else p.default)
                for p in list(inspect.signature(getattr(fake, name)).parameters.values())[1:] if p.name != "robot"]
        assert [n for n, _ in ours] == [n for n, _ in documented], f"{cls}.{name}"
        for (n, default), (_, text) in zip(ours, documented):
            if text is not None and not text.startswith("<"):
                assert repr(default).lower() == text.lower() or str(default) == text, f"{cls}.{name}({n})"


# ---------------------------------------------------------------- moves
def test_free_moves_use_the_limits_and_take_the_simulators_profile_time():
    robot = FakeRobot()
    arm = arm_on(robot, speed_m_s=0.25, accel_m_s2=1.2)
    target = [0.60, -0.20, 0.40, *DOWN]
    duration = arm.move(target)
    assert moves(robot)[-1] == ("moveL", target, 0.25, 1.2, False)
    assert duration == pytest.approx(move_time(HOME[:3], target[:3], 0.25, 1.2), abs=0.005)
    assert robot.pose[:3] == pytest.approx(target[:3])


@pytest.mark.parametrize("xyz", [(0.95, -0.30, 0.40), (0.45, -0.30, 0.05), (0.45, 0.20, 0.40)])
def test_a_target_outside_the_workspace_is_refused_and_nothing_is_sent(xyz):
    robot = FakeRobot()
    arm = arm_on(robot)
    with pytest.raises(AdapterError, match=r"outside the workspace box .*world.arm.workspace_min"):
        arm.move([*xyz, *DOWN])
    with pytest.raises(AdapterError, match="outside the workspace box"):
        arm.descend([*xyz, *DOWN])
    assert moves(robot) == []


def test_the_descent_stops_on_the_force_guard():
    robot = FakeRobot()
    robot.surface_z = 0.30
    arm = arm_on(robot, force_guard_n=40.0, descent_speed_m_s=0.05)
    arm.move([0.5, -0.3, 0.40, *DOWN])
    motion = arm.descend([0.5, -0.3, 0.25, *DOWN])
    assert motion.collided and motion.peak_force_n > 40.0
    assert ("stopL", 10.0, False) in robot.calls
    assert moves(robot)[-1][2:] == (0.05, 1.2, True)        # asynchronous, at the descent speed
    # 40 N on a 4000 N/m spring is 10 mm in; one 8 ms poll at 5 cm/s is 0.4 mm more
    assert 0.30 - 0.0115 < robot.pose[2] < 0.30 - 0.0095


def test_a_free_descent_arrives():
    robot = FakeRobot()
    arm = arm_on(robot)
    arm.move([0.5, -0.3, 0.40, *DOWN])
    motion = arm.descend([0.5, -0.3, 0.30, *DOWN])
    assert not motion.collided and robot.pose[2] == pytest.approx(0.30, abs=1e-6)
    assert motion.duration_s == pytest.approx(move_time((0, 0, 0.4), (0, 0, 0.3), 0.05, 1.2), abs=0.02)


def test_a_protective_stop_mid_descent_is_a_collision_then_recovery_clears_it():
    robot = FakeRobot()
    robot.protective_below_z = 0.32
    arm = arm_on(robot)
    arm.move([0.5, -0.3, 0.40, *DOWN])
    motion = arm.descend([0.5, -0.3, 0.25, *DOWN])
    assert motion.collided and arm.stop_state() == "protective"
    with pytest.raises(ArmStopped, match="protective stop"):
        arm.move(HOME)                       # moveL returns False while stopped: explained, not ignored
    stopped_at = robot.protective_since
    robot.protective_below_z = None
    arm.recover()
    unlock = next(c for c in robot.calls if c[0] == "unlockProtectiveStop")
    assert unlock[1] - stopped_at >= 5.0     # the controller refuses an unlock sooner
    assert ("reuploadScript",) in robot.calls and arm.stop_state() is None
    arm.move(HOME)
    assert robot.pose[:3] == pytest.approx(HOME[:3])


def test_an_emergency_stop_fails_and_cannot_be_cleared_from_here():
    robot = FakeRobot()
    arm = arm_on(robot)
    robot.emergency = True
    with pytest.raises(ArmStopped, match="emergency stop; release the emergency stop"):
        arm.move([0.5, -0.3, 0.40, *DOWN])
    with pytest.raises(ArmStopped, match="cannot be cleared from here"):
        arm.recover()


def test_a_false_return_with_the_arm_free_is_an_error():
    robot = FakeRobot()
    arm = arm_on(robot)
    robot.refuse_next = 1
    with pytest.raises(AdapterError, match="moveL returned False with the arm free and connected"):
        arm.move([0.5, -0.3, 0.40, *DOWN])
    robot.refuse_next = 1
    with pytest.raises(AdapterError, match="zeroFtSensor returned False"):
        arm.descend([0.5, -0.3, 0.35, *DOWN])


def test_a_dropped_link_is_reconnected_and_the_move_sent_again():
    robot = FakeRobot()
    arm = arm_on(robot)
    robot.connected = False
    target = [0.5, -0.3, 0.40, *DOWN]
    arm.move(target)
    assert ("reconnect", "receive") in robot.calls and ("reconnect", "control") in robot.calls
    assert len(moves(robot)) == 2 and robot.pose[:3] == pytest.approx(target[:3])
    robot.connected, robot.reconnects_fail = False, True
    with pytest.raises(AdapterError, match=r"link dropped and 3 reconnects failed"):
        arm.move(HOME)


def test_nothing_listening_is_one_line_naming_host_and_port():
    with pytest.raises(AdapterError, match=r"UR5 at 127.0.0.1:30004 not reachable"):
        connect_ur_rtde("127.0.0.1", -1.0)


def test_an_unlock_the_controller_refuses_is_a_stop_named_with_the_dashboards_port():
    robot = FakeRobot()
    robot.protective_below_z = 0.32
    arm = arm_on(robot, unlock_after_s=5.0)
    arm.move([0.5, -0.3, 0.40, *DOWN])
    arm.descend([0.5, -0.3, 0.25, *DOWN])
    robot.protective_since = robot.t + 1.0     # the controller counts its 5 s from later than we saw
    with pytest.raises(ArmStopped, match=r"UR5 at 192.168.1.10:29999: the protective stop was not unlocked"):
        arm.recover()
