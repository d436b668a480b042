"""A fake UR5 behind ur-rtde's own interfaces, for the arm adapter's seam (adapters/real/ur5.py).

The four classes have the names, parameters, defaults and return conventions of ur-rtde 1.6.5's
RTDEControlInterface, RTDEReceiveInterface, DashboardClient and RTDEIOInterface
(tests/test_real_ur5.py checks them against the installed module's signatures): commands return
False when the robot is stopped, the link is down or the script is not running; only asynchronous
moves can be stopped; a protective stop stops the script and can be unlocked 5 s after it happened.
Time is the robot's own clock, advanced by blocking moves and by the adapter's sleeps, so tests
take no wall time.

What the controller does by itself, the fake does in its clock too:
- the RTDE watchdog (setWatchdog / kickWatchdog): no kick within 1 / min_frequency s of robot time
  stops the program ("stop", the action ur-rtde's script sets), cutting the move short. The robot's
  clock runs only in `sleep` and blocking moves, so a sleep the adapter takes is, to the watchdog, a
  PC that went quiet for that long (the adapter's keep-alive thread kicks in wall time);
- contact detection (startContactDetection / readContactDetection / stopContactDetection, URScript
  tool_contact in the control script): once the force along the motion passes `tool_contact_n`,
  the move stops and backs off to where the contact began. `polyscope` below 5.4 (a CB3) has no
  tool_contact: as in ur-rtde's script, whose tool_contact lines exist only for 5.4 and later, the
  detection then reads a contact at once and stops nothing;
- the speed slider (RTDEIOInterface.setSpeedSlider) scales every move's speed;
- `safety_mode`, when set, is what getSafetyMode() reports (e.g. 12 or 13 on an e-Series).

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
        self.wall_x_m: float | None = None          # beyond it (larger x) the TCP feels the same spring along -x (a bin wall a push meets)
        self.protective_below_z: float | None = None  # crossing it trips a protective stop (once)
        self.drop_link_below_z: float | None = None   # crossing it drops both RTDE links (once)
        self.emergency = False
        self.protective_since: float | None = None
        self.script_running = True
        self.links = {"control": True, "receive": True}   # each interface has its own socket
        self.reconnects_fail = False
        self.refuse_next = 0                        # commands that return False with the arm free
        self.safety_mode: int | None = None         # overrides what getSafetyMode() reports
        self.polyscope = "3.15.7.106331"            # a CB3 UR5's PolyScope (no tool_contact)
        self.tool_contact_n = 15.0                  # the force at which the controller's tool_contact fires
        self.speed_slider = 1.0
        self.watchdog_hz: float | None = None
        self.last_kick = 0.0
        self.kicks = 0
        self.watchdog_trips: list[float] = []       # robot times the watchdog stopped the program
        self.stall_next_sleep = 0.0                 # the PC stalls this long in its next sleep
        self.calls: list[tuple] = []
        self._move: tuple | None = None             # (start pose, target, speed, accel, start time)
        self._op_id = 0                             # getAsyncOperationProgressEx's operation id
        self._running = False
        self._contact_watch = False
        self._contact_seen = False
        self._contact_at: list[float] | None = None  # where the force first rose

    # ------------------------------------------------------------ the seam
    def connect(self, host: str, frequency: float) -> RtdeLink:
        self.calls.append(("connect", host, frequency))
        return RtdeLink(RTDEControlInterface(host, frequency, robot=self), RTDEReceiveInterface(host, frequency, robot=self),
                        DashboardClient(host, robot=self), RTDEIOInterface(host, robot=self))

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
        stall, self.stall_next_sleep = self.stall_next_sleep, 0.0
        self.advance(seconds + stall)

    def motions(self) -> list[tuple]:
        """Every command that would move the arm (or stop it moving)."""
        return [c for c in self.calls if c[0] in ("moveL", "stopL", "moveUntilContact", "speedL", "zeroFtSensor")]

    # ------------------------------------------------------------ physics of a sort
    def advance(self, seconds: float) -> None:
        """Run the asynchronous move (if any) for `seconds` of robot time."""
        step = 0.002
        end = self.t + seconds
        while self.t < end - 1e-12:
            self.t = min(end, self.t + step)
            if self.watchdog_hz and self.script_running and self.t - self.last_kick > 1.0 / self.watchdog_hz:
                self.watchdog_trips.append(self.t)
                self.script_running = False
                self._end_move()
            if self._move is None:
                continue
            start, target, v, a, t0 = self._move
            d = math.dist(start[:3], target[:3])
            s = _position(self.t - t0, d, v * self.speed_slider, a) if d > 0 else 0.0
            self.pose[:3] = [p + (q - p) * (s / d if d > 0 else 1.0) for p, q in zip(start[:3], target[:3])]
            self.pose[3:] = list(target[3:])
            if self._tripped() or self._contact():
                return
            if s >= d:
                self._end_move()

    def _end_move(self) -> None:
        self._move, self._running = None, False

    def _contact(self) -> bool:
        fz = self.force()[2]
        if fz > 0 and self._contact_at is None:
            self._contact_at = list(self.pose)
        if self._contact_watch and self.polyscope_at_least(5, 4) and fz > self.tool_contact_n:
            self._contact_seen, self._contact_watch = True, False
            self.pose = list(self._contact_at)            # backs off to where the contact began
            self._end_move()
            return True
        return False

    def polyscope_at_least(self, major: int, minor: int) -> bool:
        parts = tuple(int(p) for p in self.polyscope.split(".")[:2])
        return parts >= (major, minor)

    def _tripped(self) -> bool:
        if self.drop_link_below_z is not None and self.pose[2] < self.drop_link_below_z:
            self.drop_link_below_z, self.connected = None, False     # the cable is pulled; the arm moves on
        if self.protective_below_z is not None and self.pose[2] < self.protective_below_z:
            self.protective_since, self.protective_below_z = self.t, None
            self.script_running = False
            self._end_move()
            return True
        return False

    def force(self) -> list[float]:
        fx = fz = 0.0
        if self.surface_z is not None and self.pose[2] < self.surface_z:
            fz = self.stiffness_n_m * (self.surface_z - self.pose[2])
        if self.wall_x_m is not None and self.pose[0] > self.wall_x_m:
            fx = -self.stiffness_n_m * (self.pose[0] - self.wall_x_m)
        return [fx, 0.0, fz, 0.0, 0.0, 0.0]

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
        r._contact_at = None
        if asynchronous:
            r._op_id, r._running = r._op_id + 1, True
            return True
        r.advance(profile_time(math.dist(r.pose[:3], pose[:3]), speed * r.speed_slider, acceleration) + 0.002)
        return r.free()          # a blocking move cut short by a stop returns False

    def stopL(self, a: float = 10.0, asynchronous: bool = False) -> None:
        self.robot.calls.append(("stopL", a, asynchronous))
        self.robot._end_move()

    def zeroFtSensor(self) -> bool:
        self.robot.calls.append(("zeroFtSensor",))
        return not self._refused()

    def getAsyncOperationProgressEx(self) -> "AsyncOperationStatus":
        return AsyncOperationStatus(self.robot._op_id, self.robot._running)

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:
        r = self.robot
        r.calls.append(("setWatchdog", min_frequency))
        if not r.free():
            return False
        r.watchdog_hz, r.last_kick = min_frequency, r.t
        return True

    def kickWatchdog(self) -> bool:
        r = self.robot
        if not (r.connected and r.script_running):
            return False
        r.last_kick, r.kicks = r.t, r.kicks + 1
        return True

    def startContactDetection(self, direction: list[float] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]) -> bool:
        r = self.robot
        r.calls.append(("startContactDetection", list(direction)))
        if self._refused():
            return False
        r._contact_watch = True
        # ur-rtde's script before PolyScope 5.4 has no tool_contact: its contact thread reports at once
        r._contact_seen = not r.polyscope_at_least(5, 4)
        return True

    def readContactDetection(self) -> bool:
        return self.robot._contact_seen

    def stopContactDetection(self) -> bool:
        r = self.robot
        r.calls.append(("stopContactDetection",))
        r._contact_watch = False
        seen, r._contact_seen = r._contact_seen, False
        return seen or r.free()

    def isProgramRunning(self) -> bool:
        return self.robot.script_running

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
        r.watchdog_hz = None          # a new script: no watchdog until it is set again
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
        if self.robot.safety_mode is not None:
            return self.robot.safety_mode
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

    def polyscopeVersion(self) -> str:
        return self.robot.polyscope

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


class RTDEIOInterface:
    def __init__(self, hostname: str, verbose: bool = False, use_upper_range_registers: bool = False, *,
                 robot: FakeRobot):
        self.robot = robot

    def setSpeedSlider(self, arg0: float) -> bool:
        self.robot.calls.append(("setSpeedSlider", arg0))
        if not (self.robot.connected and 0.0 <= arg0 <= 1.0):
            return False
        self.robot.speed_slider = arg0
        return True

    def disconnect(self) -> None:
        self.robot.calls.append(("disconnect", "io"))


class AsyncOperationStatus:
    """What getAsyncOperationProgressEx() returns (the operation id counts up with each asynchronous move)."""

    def __init__(self, op_id: int, running: bool):
        self._id, self._running = op_id, running

    def operationId(self) -> int:
        return self._id

    def isAsyncOperationRunning(self) -> bool:
        return self._running

    def progress(self) -> int:
        return 0 if self._running else -1
