"""The UR5 through ur-rtde: linear moves under speed and acceleration limits, a force-guarded
descent, the safety stops, reconnects, and a workspace box no move leaves.

    arm = UR5Arm(ArmConfig(host="192.168.1.10")); arm.open()
    arm.move(arm.cfg.home); motion = arm.descend(grasp_pose)

ur-rtde is used through a thin seam, `RtdeLink` (its control, receive and dashboard interfaces as
`connect_ur_rtde` builds them), so that tests fill it with a fake of ur-rtde's own signatures and
return conventions: ur-rtde has no simulation mode, and URSim does not run here. Conventions that
shape this module (ur-rtde 1.6.5):

- commands return False instead of raising when the robot is stopped or the control script is not
  running, so every return is checked and explained (a stop, a lost link, or a refused command);
- only asynchronous moves can be stopped, so the descent is an asynchronous moveL watched through the
  TCP force on the receive interface and stopped with stopL when the force passes the guard;
- a protective stop can be unlocked through the dashboard only 5 s after it happened, and the
  control script must be uploaded again after it.

Free moves use the limits of `[world.arm]`, by default the simulator's (0.25 m/s, 1.2 m/s^2), so a
real t_e and a simulated t_e are times of the same motion profile (adapters/core/motion.py).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from adapters.core.errors import AdapterError
from adapters.core.values import Motion
from adapters.real.config import ArmConfig, inside

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
# getSafetyMode()
SAFETY_PROTECTIVE_STOP = 3
SAFETY_SAFEGUARD_STOP = 5
SAFETY_EMERGENCY = (6, 7)       # system / robot emergency stop
SAFETY_FAULTS = (8, 9)          # violation, fault
ARRIVED_M = 0.001               # an asynchronous move has ended when progress < 0 and the TCP is this close


class ArmStopped(AdapterError):
    """The robot's safety system stopped it (protective, safeguard or emergency stop)."""


@dataclass
class RtdeLink:
    """What the arm needs of ur-rtde: RTDEControlInterface, RTDEReceiveInterface, DashboardClient."""

    control: Any
    receive: Any
    dashboard: Any


def connect_ur_rtde(host: str, frequency: float) -> RtdeLink:
    """ur-rtde's interfaces to `host`; each constructor connects (and raises RuntimeError) at once."""
    import dashboard_client
    import rtde_control
    import rtde_receive

    parts: list[Any] = []
    for port, make in ((RTDE_PORT, lambda: rtde_receive.RTDEReceiveInterface(host, frequency)),
                       (RTDE_PORT, lambda: rtde_control.RTDEControlInterface(host, frequency)),
                       (DASHBOARD_PORT, lambda: _dashboard(dashboard_client, host))):
        try:
            parts.append(make())
        except RuntimeError as exc:
            for made in parts:
                made.disconnect()
            raise AdapterError(f"UR5 at {host}:{port} not reachable ({exc}); check world.arm.host, the "
                               "network and that the robot is in remote control") from None
    receive, control, dashboard = parts
    return RtdeLink(control, receive, dashboard)


def _dashboard(module: Any, host: str) -> Any:
    client = module.DashboardClient(host, DASHBOARD_PORT)
    client.connect()
    return client


def tool_rotvec(yaw_rad: float) -> list[float]:
    """Axis-angle of the tool pointing straight down (its z along base -z), turned by `yaw_rad` about base z."""
    # R = Rz(yaw) @ Rx(pi): a rotation by pi about the axis (cos(yaw/2), sin(yaw/2), 0)
    half = yaw_rad / 2
    return [math.pi * math.cos(half), math.pi * math.sin(half), 0.0]


class UR5Arm:
    def __init__(self, cfg: ArmConfig, connect: Callable[[str, float], RtdeLink] = connect_ur_rtde,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self.cfg = cfg
        self._connect = connect
        self._clock, self._sleep = clock, sleep
        self.link: RtdeLink | None = None
        self._stopped_at: float | None = None    # when a protective stop was first seen

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self.link is None:
            self.link = self._connect(self.cfg.host, self.cfg.frequency_hz)
        stop = self.stop_state()
        if stop == "emergency":
            raise ArmStopped(f"UR5 at {self.cfg.host}: emergency stop pressed; release it and power on from the pendant")

    def close(self) -> None:
        if self.link is not None:
            link, self.link = self.link, None
            for call in (link.control.stopScript, link.control.disconnect, link.receive.disconnect,
                         link.dashboard.disconnect):
                with contextlib.suppress(RuntimeError):   # a link that is already gone has nothing to close
                    call()

    # ------------------------------------------------------------ state
    def stop_state(self) -> str | None:
        """'protective', 'emergency', 'safeguard' or 'fault' while the safety system holds the arm; None when free."""
        r = self._live().receive
        if r.isEmergencyStopped() or r.getSafetyMode() in SAFETY_EMERGENCY:
            return "emergency"
        if r.isProtectiveStopped() or r.getSafetyMode() == SAFETY_PROTECTIVE_STOP:
            if self._stopped_at is None:
                self._stopped_at = self._clock()
            return "protective"
        mode = r.getSafetyMode()
        if mode == SAFETY_SAFEGUARD_STOP:
            return "safeguard"
        if mode in SAFETY_FAULTS:
            return "fault"
        return None

    def tcp_pose(self) -> list[float]:
        return list(self._live().receive.getActualTCPPose())

    def _live(self) -> RtdeLink:
        if self.link is None:
            raise AdapterError("UR5: not connected (open the world first)")
        return self.link

    def check_workspace(self, pose: Sequence[float]) -> None:
        """AdapterError, before anything is sent, for a TCP position outside the workspace box."""
        c = self.cfg
        if len(pose) != 6 or not all(math.isfinite(v) for v in pose):
            raise AdapterError(f"UR5 target {list(pose)} refused: a pose is 6 finite numbers [x, y, z, rx, ry, rz]")
        if not inside(pose[:3], c.workspace_min, c.workspace_max):
            xyz = ", ".join(f"{v:.3f}" for v in pose[:3])
            raise AdapterError(f"UR5 target ({xyz}) m refused: outside the workspace box {c.workspace_min} - "
                               f"{c.workspace_max} (world.arm.workspace_min / workspace_max)")

    # ------------------------------------------------------------ commands
    def _command(self, what: str, call: Callable[[Any], Any]) -> Any:
        """One control-interface command whose False return is explained: the safety system stopped
        the arm (ArmStopped), the link dropped (reconnect, then the command once more), or the
        controller refused it (AdapterError)."""
        for attempt in (1, 2):
            try:
                ok = call(self._live().control)
            except RuntimeError as exc:     # ur-rtde raises on a socket that broke mid-call
                ok, error = False, exc
            else:
                error = None
            if ok is not False:
                return ok
            stop = self.stop_state()
            if stop is not None:
                raise ArmStopped(f"UR5 {what}: the arm is in a {stop} stop" + _what_next(stop))
            if attempt == 1 and not self._connected():
                self.reconnect()
                continue
            cause = f" ({error})" if error else ""
            raise AdapterError(f"UR5 {what} returned False with the arm free and connected{cause}: is the "
                               "control script running (remote control, no program on the pendant)?")
        raise AssertionError("unreachable")

    def _connected(self) -> bool:
        link = self._live()
        return bool(link.control.isConnected() and link.receive.isConnected())

    def reconnect(self) -> None:
        link = self._live()
        for _ in range(self.cfg.reconnect_tries):
            if (link.receive.isConnected() or link.receive.reconnect()) and \
               (link.control.isConnected() or link.control.reconnect()):
                return
            self._sleep(0.5)
        raise AdapterError(f"UR5 at {self.cfg.host}:{RTDE_PORT}: link dropped and {self.cfg.reconnect_tries} "
                           "reconnects failed")

    def move(self, pose: Sequence[float], speed: float | None = None, accel: float | None = None) -> float:
        """A blocking linear move under the limits; returns its duration (wall clock)."""
        self.check_workspace(pose)
        speed = self.cfg.speed_m_s if speed is None else speed
        accel = self.cfg.accel_m_s2 if accel is None else accel
        start = self._clock()
        self._command("moveL", lambda c: c.moveL(list(pose), speed, accel, False))
        return self._clock() - start

    def descend(self, pose: Sequence[float]) -> Motion:
        """The guarded descent to `pose`: an asynchronous moveL at the descent speed, stopped when the
        TCP force passes the guard. A protective stop on the way is a collision too (the safety
        system's own force limit); an emergency stop raises."""
        c = self.cfg
        self.check_workspace(pose)
        self._command("zeroFtSensor", lambda ctl: ctl.zeroFtSensor())
        start = self._clock()
        self._command("moveL (descent)", lambda ctl: ctl.moveL(list(pose), c.descent_speed_m_s, c.accel_m_s2, True))
        distance = math.dist(self.tcp_pose()[:3], pose[:3])
        deadline = start + 2 * distance / c.descent_speed_m_s + 2.0
        peak = 0.0
        while True:
            self._sleep(c.poll_s)
            stop = self.stop_state()
            if stop == "protective":
                return Motion(self._clock() - start, collided=True, peak_force_n=peak)
            if stop is not None:
                raise ArmStopped(f"UR5 descent: the arm is in a {stop} stop" + _what_next(stop))
            force = math.hypot(*self._live().receive.getActualTCPForce()[:3])
            peak = max(peak, force)
            if force > c.force_guard_n:
                self._live().control.stopL(10.0, False)
                return Motion(self._clock() - start, collided=True, peak_force_n=peak)
            if self._live().control.getAsyncOperationProgress() < 0 and \
               math.dist(self.tcp_pose()[:3], pose[:3]) <= ARRIVED_M:
                return Motion(self._clock() - start, collided=False, peak_force_n=peak)
            if self._clock() > deadline:
                self._live().control.stopL(10.0, False)
                raise AdapterError(f"UR5 descent did not arrive within {deadline - start:.1f} s; stopped")

    def recover(self) -> None:
        """Clear a protective stop (through the dashboard, once the controller allows it) and upload
        the control script again; an emergency stop needs a person."""
        stop = self.stop_state()
        if stop is None:
            return
        if stop != "protective":
            raise ArmStopped(f"UR5: {stop} stop; it cannot be cleared from here" + _what_next(stop))
        wait = self._stopped_at + self.cfg.unlock_after_s - self._clock()
        if wait > 0:
            self._sleep(wait)
        dashboard = self._live().dashboard
        try:      # the dashboard's commands return nothing and raise when the controller refuses
            dashboard.closeSafetyPopup()
            dashboard.unlockProtectiveStop()
        except RuntimeError as exc:
            raise ArmStopped(f"UR5 at {self.cfg.host}:{DASHBOARD_PORT}: the protective stop was not unlocked "
                             f"({exc}); clear it on the pendant") from None
        self._stopped_at = None
        if self.stop_state() is not None:
            raise ArmStopped("UR5: the protective stop did not clear; clear it on the pendant")
        self._command("reuploadScript", lambda ctl: ctl.reuploadScript())


def _what_next(stop: str) -> str:
    return {
        "protective": "; it is cleared on the way home (reset) 5 s after it happened",
        "emergency": "; release the emergency stop, power on and brake release from the pendant",
        "safeguard": "; close the safeguard (door, light curtain) to go on",
        "fault": "; see the pendant's log, then power-cycle the controller",
    }[stop]
