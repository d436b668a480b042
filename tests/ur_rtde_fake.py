"""A fake UR5 behind ur-rtde's own interfaces, for the arm adapter's seam (adapters/real/ur5.py).

The three classes have the names, parameters, defaults and return conventions of ur-rtde 1.6.5's
RTDEControlInterface, RTDEReceiveInterface and DashboardClient (tests/test_real_ur5.py checks them
against the installed module's signatures): commands return False when the robot is stopped, the
link is down or the script is not running; only asynchronous moves can be stopped; a protective
stop stops the script and can be unlocked 5 s after it happened. Time is the robot's own clock,
advanced by blocking moves and by the adapter's sleeps, so tests take no wall time.

    robot = FakeRobot(); arm = UR5Arm(cfg, connect=robot.connect, clock=robot.clock, sleep=robot.sleep)
"""

from __future__ import annotations

import math

from adapters.core.motion import profile_time
from adapters.real.ur5 import RtdeLink


def _position(t: float, distance: float, v: float, a: float) -> float:
    """How far a rest-to-rest trapezoidal move of `distance` has gone after `t` seconds."""
    total = profile_time(distance, v, a)
    if t >= total:
        return distance
    v_peak = min(v, math.sqrt(distance * a))
    t_acc = v_peak / a
    if t < t_acc:
        return 0.5 * a * t * t
    if t > total - t_acc:
        r = total - t
        return distance - 0.5 * a * r * r
    return 0.5 * a * t_acc * t_acc + v_peak * (t - t_acc)


class FakeRobot:
    def __init__(self, pose=(0.45, -0.30, 0.55, math.pi, 0.0, 0.0)):
        self.t = 0.0
        self.pose = list(pose)
        self.surface_z: float | None = None        # below it the TCP feels a spring ...
        self.stiffness_n_m = 4000.0                 # ... of this stiffness
        self.protective_below_z: float | None = None  # crossing it trips a protective stop (once)
        self.emergency = False
        self.protective_since: float | None = None
        self.script_running = True
        self.links = {"control": True, "receive": True}   # each interface has its own socket
        self.reconnects_fail = False
        self.refuse_next = 0                        # commands that return False with the arm free
        self.calls: list[tuple] = []
        self._move: tuple | None = None             # (start pose, target, speed, accel, start time)
        self._progress = -1

    # ------------------------------------------------------------ the seam
    def connect(self, host: str, frequency: float) -> RtdeLink:
        self.calls.append(("connect", host, frequency))
        return RtdeLink(RTDEControlInterface(host, frequency, robot=self), RTDEReceiveInterface(host, frequency, robot=self),
                        DashboardClient(host, robot=self))

    @property
    def connected(self) -> bool:
        return all(self.links.values())

    @connected.setter
    def connected(self, up: bool) -> None:
        """Drop (or restore) both RTDE links, as a pulled cable does."""
        self.links = {name: up for name in self.links}

    def _reconnect(self, name: str) -> bool:
        self.calls.append(("reconnect", name))
        if not self.reconnects_fail:
            self.links[name] = True
        return self.links[name]

    def clock(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.advance(seconds)

    # ------------------------------------------------------------ physics of a sort
    def advance(self, seconds: float) -> None:
        """Run the asynchronous move (if any) for `seconds` of robot time."""
        step = 0.002
        end = self.t + seconds
        while self.t < end - 1e-12:
            self.t = min(end, self.t + step)
            if self._move is None:
                continue
            start, target, v, a, t0 = self._move
            d = math.dist(start[:3], target[:3])
            s = _position(self.t - t0, d, v, a) if d > 0 else 0.0
            self.pose[:3] = [p + (q - p) * (s / d if d > 0 else 1.0) for p, q in zip(start[:3], target[:3])]
            self.pose[3:] = list(target[3:])
            if self._tripped():
                return
            if s >= d:
                self._move, self._progress = None, -1

    def _tripped(self) -> bool:
        if self.protective_below_z is not None and self.pose[2] < self.protective_below_z:
            self.protective_since, self.protective_below_z = self.t, None
            self.script_running = False
            self._move, self._progress = None, -1
            return True
        return False

    def force(self) -> list[float]:
        fz = 0.0
        if self.surface_z is not None and self.pose[2] < self.surface_z:
            fz = self.stiffness_n_m * (self.surface_z - self.pose[2])
        return [0.0, 0.0, fz, 0.0, 0.0, 0.0]

    def free(self) -> bool:
        """Whether a command would be carried out now."""
        return self.connected and self.script_running and not self.emergency and self.protective_since is None

    def stopped_state(self) -> bool:
        return self.emergency or self.protective_since is not None


class RTDEControlInterface:
    FLAG_UPLOAD_SCRIPT = 1

    def __init__(self, hostname: str, frequency: float = -1.0, flags: int = 1, ur_cap_port: int = 50002,
                 rt_priority: int = 0, *, robot: FakeRobot):
        self.robot = robot

    def _refused(self) -> bool:
        r = self.robot
        if r.refuse_next > 0 and r.free():
            r.refuse_next -= 1
            return True
        return not r.free()

    def moveL(self, pose: list[float], speed: float = 0.25, acceleration: float = 1.2,
              asynchronous: bool = False) -> bool:
        r = self.robot
        r.calls.append(("moveL", list(pose), speed, acceleration, asynchronous))
        if self._refused():
            return False
        r._move = (list(r.pose), list(pose), speed, acceleration, r.t)
        r._progress = 0
        if asynchronous:
            return True
        r.advance(profile_time(math.dist(r.pose[:3], pose[:3]), speed, acceleration) + 0.002)
        return r.free()          # a blocking move cut short by a stop returns False

    def stopL(self, a: float = 10.0, asynchronous: bool = False) -> None:
        self.robot.calls.append(("stopL", a, asynchronous))
        self.robot._move, self.robot._progress = None, -1

    def zeroFtSensor(self) -> bool:
        self.robot.calls.append(("zeroFtSensor",))
        return not self._refused()

    def getAsyncOperationProgress(self) -> int:
        return self.robot._progress

    def isConnected(self) -> bool:
        return self.robot.links["control"]

    def reconnect(self) -> bool:
        return self.robot._reconnect("control")

    def reuploadScript(self) -> bool:
        r = self.robot
        r.calls.append(("reuploadScript",))
        if not r.connected or r.stopped_state():
            return False
        r.script_running = True
        return True

    def stopScript(self) -> None:
        self.robot.script_running = False

    def disconnect(self) -> None:
        self.robot.calls.append(("disconnect", "control"))


class RTDEReceiveInterface:
    def __init__(self, hostname: str, frequency: float = -1.0, variables: list[str] = [], verbose: bool = False,
                 use_upper_range_registers: bool = False, rt_priority: int = 0, *, robot: FakeRobot):
        self.robot = robot

    def getActualTCPPose(self) -> list[float]:
        return list(self.robot.pose)

    def getActualTCPForce(self) -> list[float]:
        return self.robot.force()

    def isProtectiveStopped(self) -> bool:
        return self.robot.protective_since is not None

    def isEmergencyStopped(self) -> bool:
        return self.robot.emergency

    def getSafetyMode(self) -> int:
        if self.robot.emergency:
            return 7
        return 3 if self.robot.protective_since is not None else 1

    def isConnected(self) -> bool:
        return self.robot.links["receive"]

    def reconnect(self) -> bool:
        return self.robot._reconnect("receive")

    def disconnect(self) -> None:
        self.robot.calls.append(("disconnect", "receive"))


class DashboardClient:
    def __init__(self, hostname: str, port: int = 29999, verbose: bool = False, *, robot: FakeRobot):
        self.robot = robot

    def connect(self, timeout_ms: int = 2000) -> None:
        pass

    def closeSafetyPopup(self) -> None:
        self.robot.calls.append(("closeSafetyPopup",))

    def unlockProtectiveStop(self) -> None:
        r = self.robot
        r.calls.append(("unlockProtectiveStop", r.t))
        if r.protective_since is not None and r.t - r.protective_since < 5.0:
            # the controller's answer within 5 s of the stop, which ur-rtde raises
            raise RuntimeError("Unlock protective stop failure: Cannot unlock protective stop until 5s after occurrence")
        r.protective_since = None

    def disconnect(self) -> None:
        self.robot.calls.append(("disconnect", "dashboard"))
