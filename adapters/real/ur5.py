"""The UR5 through ur-rtde: linear moves under speed and acceleration limits, a guarded descent
(and guarded moves for pushes), the RTDE watchdog, the safety modes, reconnects, a dry run, and a
workspace box no move leaves.

    arm = UR5Arm(ArmConfig(host="192.168.1.10")); arm.open()
    arm.move(arm.cfg.home); motion = arm.descend(grasp_pose)

ur-rtde is used through a thin seam, `RtdeLink` (its control, receive, dashboard and IO interfaces
as `connect_ur_rtde` builds them), so that tests fill it with a fake of ur-rtde's own signatures and
return conventions: ur-rtde has no simulation mode, and URSim does not run here. Conventions that
shape this module (ur-rtde 1.6.5):

- commands return False instead of raising when the robot is stopped or the control script is not
  running, so every return is checked and explained (a stop, a lost link, or a refused command);
- only asynchronous moves can be stopped, and a blocking call sends nothing for as long as it
  blocks, which would starve the RTDE watchdog: so every move is an asynchronous moveL, watched
  to its end (getAsyncOperationProgressEx) by a loop that kicks the watchdog at every poll; a
  guarded move is stopped by the controller's own contact detection (tool_contact, PolyScope 5.4+)
  and, read here, by stopL when the TCP force passes the guard;
- a protective stop can be unlocked through the dashboard only 5 s after it happened, and the
  control script must be uploaded again after it.

Free moves use the limits of `[world.arm]`, by default the simulator's (0.25 m/s, 1.2 m/s^2), so a
real t_e and a simulated t_e are times of the same motion profile (adapters/core/motion.py).
"""

from __future__ import annotations

import contextlib
import math
import re
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import structlog

from adapters.core.errors import AdapterError, ConfigError
from adapters.core.motion import move_time
from adapters.core.values import Motion
from adapters.real.config import ArmConfig, inside

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
# getSafetyMode(): UR's safety modes (the RTDE guide's `safety_mode`; 10-13 are e-Series only).
# 1 normal and 2 reduced let the arm move; every other mode holds it, and is read as what it is.
SAFETY_FREE = (1, 2)
SAFETY_PROTECTIVE_STOP = 3
SAFETY_EMERGENCY = (6, 7)       # system / robot emergency stop
SAFETY_MODES = {
    3: ("protective", "protective stop"),
    4: ("recovery", "recovery mode"),
    5: ("safeguard", "safeguard stop"),
    6: ("emergency", "system emergency stop"),
    7: ("emergency", "robot emergency stop"),
    8: ("fault", "safety violation"),
    9: ("fault", "safety fault"),
    10: ("fault", "joint id validation"),
    11: ("fault", "undefined safety mode"),
    12: ("safeguard", "automatic-mode safeguard stop"),
    13: ("safeguard", "three-position enabling stop"),
}
ARRIVED_M = 0.001               # a move that ended this close to its target arrived
TOOL_CONTACT_SINCE = (5, 4)     # URScript tool_contact (ur-rtde's contact detection): PolyScope 5.4, e-Series

log = structlog.get_logger("graspcell.real")


class ArmStopped(AdapterError):
    """The robot's safety system stopped it (protective, safeguard or emergency stop)."""


@dataclass
class RtdeLink:
    """What the arm needs of ur-rtde: RTDEControlInterface, RTDEReceiveInterface, DashboardClient
    and RTDEIOInterface (for the speed slider)."""

    control: Any
    receive: Any
    dashboard: Any
    io: Any = None


def connect_ur_rtde(host: str, frequency: float) -> RtdeLink:
    """ur-rtde's interfaces to `host`; each constructor connects (and raises RuntimeError) at once."""
    import dashboard_client
    import rtde_control
    import rtde_io
    import rtde_receive

    parts: list[Any] = []
    for port, make in ((RTDE_PORT, lambda: rtde_receive.RTDEReceiveInterface(host, frequency)),
                       (RTDE_PORT, lambda: rtde_control.RTDEControlInterface(host, frequency)),
                       (DASHBOARD_PORT, lambda: _dashboard(dashboard_client, host)),
                       (RTDE_PORT, lambda: rtde_io.RTDEIOInterface(host))):
        try:
            parts.append(make())
        except RuntimeError as exc:
            for made in parts:
                made.disconnect()
            raise AdapterError(f"UR5 at {host}:{port} not reachable ({exc}); check world.arm.host, the "
                               "network and that the robot is in remote control") from None
    receive, control, dashboard, io = parts
    return RtdeLink(control, receive, dashboard, io)


def _dashboard(module: Any, host: str) -> Any:
    client = module.DashboardClient(host, DASHBOARD_PORT)
    client.connect()
    return client


def tool_rotvec(yaw_rad: float) -> list[float]:
    """Axis-angle of the tool pointing straight down (its z along base -z), turned by `yaw_rad` about base z."""
    # R = Rz(yaw) @ Rx(pi): a rotation by pi about the axis (cos(yaw/2), sin(yaw/2), 0)
    half = yaw_rad / 2
    return [math.pi * math.cos(half), math.pi * math.sin(half), 0.0]


def polyscope_version(text: str) -> tuple[int, int] | None:
    """(major, minor) of what DashboardClient.polyscopeVersion() returns ("5.11.1.108318", or the
    dashboard's "URSoftware 3.15.7.106331 ..."), None when it names none."""
    found = re.search(r"(\d+)\.(\d+)", text or "")
    return (int(found.group(1)), int(found.group(2))) if found else None


class _Keepalive:
    """Kicks the RTDE watchdog from its own thread while no move is being watched, so that the
    controller stops the program only when this process (or its link) stalls, not while the policy
    thinks. During a move the watching loop kicks it itself, and this thread holds off: a stalled
    loop then trips the watchdog."""

    def __init__(self, kick: Callable[[], None], period_s: float):
        self._kick, self.period_s = kick, period_s
        self.holding = threading.Event()            # set while a move's loop kicks itself
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ur5-watchdog", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            if not self.holding.is_set():
                with contextlib.suppress(RuntimeError):   # a dropped link is the next command's to explain
                    self._kick()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2 * self.period_s + 1.0)


class UR5Arm:
    def __init__(self, cfg: ArmConfig, connect: Callable[[str, float], RtdeLink] = connect_ur_rtde,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 dry_run: bool = False):
        self.cfg = cfg
        self._connect = connect
        self._clock, self._sleep = clock, sleep
        self.dry_run = dry_run
        """Validate and log every motion, send none (`[world] dry_run`): the arm stays where it is."""
        self.link: RtdeLink | None = None
        self.guard = cfg.guard                   # "tool_contact" or "force" once open ("auto" resolved)
        self.dry_moves: list[tuple[str, list[float], float]] = []   # what a dry run would have sent
        self._stopped_at: float | None = None    # when a protective stop was first seen
        self._pose: list[float] | None = None    # dry run: where the arm would be
        self._lock = threading.RLock()           # ur-rtde's interfaces are not thread-safe
        self._keepalive: _Keepalive | None = None

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self.link is None:
            self.link = self._connect(self.cfg.host, self.cfg.frequency_hz)
        stop = self.stop_state()
        if stop == "emergency":
            raise ArmStopped(f"UR5 at {self.cfg.host}: emergency stop pressed; release it and power on from the pendant")
        self.guard = self._choose_guard()
        if self.dry_run:
            self._pose = list(self._live().receive.getActualTCPPose())
            log.warning("dry run: the UR5 will not move", host=self.cfg.host, tcp=[round(v, 4) for v in self._pose],
                        speed_scale=self.cfg.speed_scale, guard=self.guard)
            return
        if self._keepalive is None:
            self._set_speed_slider()
            self._command("setWatchdog", lambda c: c.setWatchdog(self.cfg.watchdog_hz))
            self._keepalive = _Keepalive(self._kick, 1.0 / (3 * self.cfg.watchdog_hz))

    def _choose_guard(self) -> str:
        """`guard = "auto"`: the controller's contact detection where PolyScope has it (5.4, e-Series),
        else the force guard read from here (a CB3); the choice is logged."""
        try:
            with self._lock:
                version = polyscope_version(self._live().dashboard.polyscopeVersion())
        except RuntimeError:
            version = None
        if self.cfg.guard == "tool_contact" and version is not None and version < TOOL_CONTACT_SINCE:
            raise ConfigError(f"world.arm.guard: 'tool_contact' needs PolyScope 5.4 or later (an e-Series); the "
                              f"controller at {self.cfg.host} runs {version[0]}.{version[1]}: allowed here: force, auto")
        if self.cfg.guard != "auto":
            return self.cfg.guard
        guard = "tool_contact" if version is not None and version >= TOOL_CONTACT_SINCE else "force"
        log.info("UR5 guard", guard=guard, polyscope=".".join(map(str, version)) if version else "unknown")
        return guard

    def _set_speed_slider(self) -> None:
        io = self._live().io
        if io is None:
            return
        with self._lock:
            ok = io.setSpeedSlider(self.cfg.speed_scale)
        if ok is False:
            raise AdapterError(f"UR5 at {self.cfg.host}: setSpeedSlider({self.cfg.speed_scale}) refused "
                               "(world.arm.speed_scale; the RTDE IO interface)")

    def close(self) -> None:
        if self._keepalive is not None:
            self._keepalive.stop()
            self._keepalive = None
        if self.link is not None:
            link, self.link = self.link, None
            calls = [link.control.stopScript, link.control.disconnect, link.receive.disconnect, link.dashboard.disconnect]
            if link.io is not None:
                calls.append(link.io.disconnect)
            for call in calls:
                with contextlib.suppress(RuntimeError):   # a link that is already gone has nothing to close
                    call()

    def _kick(self) -> None:
        with self._lock:
            if self.link is not None:
                self.link.control.kickWatchdog()

    # ------------------------------------------------------------ state
    def stop_state(self) -> str | None:
        """'protective', 'emergency', 'safeguard', 'recovery' or 'fault' while the safety system holds the arm
        (`stop_mode()` names which mode); None when it is free (normal or reduced mode)."""
        kind, _ = self._stop()
        return kind

    def stop_mode(self) -> str:
        """The safety mode holding the arm, as UR names it ("automatic-mode safeguard stop (mode 12)");
        empty when free."""
        return self._stop()[1]

    def _stop(self) -> tuple[str | None, str]:
        with self._lock:
            r = self._live().receive
            emergency, protective, mode = r.isEmergencyStopped(), r.isProtectiveStopped(), r.getSafetyMode()
        if mode in SAFETY_EMERGENCY or (emergency and mode in SAFETY_FREE):
            kind, name = "emergency", SAFETY_MODES.get(mode, ("", "emergency stop"))[1]
        elif mode == SAFETY_PROTECTIVE_STOP or (protective and mode in SAFETY_FREE):
            kind, name = "protective", "protective stop"
        elif mode in SAFETY_FREE:
            kind, name = None, ""
        else:
            kind, name = SAFETY_MODES.get(mode, ("fault", "an unknown safety mode"))
        if kind == "protective":
            if self._stopped_at is None:
                self._stopped_at = self._clock()
        return kind, (f"{name} (safety mode {mode})" if kind else "")

    def tcp_pose(self) -> list[float]:
        if self.dry_run and self._pose is not None:
            return list(self._pose)
        with self._lock:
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

    def _check_speed(self, what: str, speed: float, accel: float) -> None:
        c = self.cfg
        if not (0 < speed <= max(c.speed_m_s, c.descent_speed_m_s) and 0 < accel <= c.accel_m_s2):
            raise AdapterError(f"UR5 {what} at {speed:g} m/s, {accel:g} m/s^2 refused: above the limits "
                               f"world.arm.speed_m_s = {c.speed_m_s:g}, accel_m_s2 = {c.accel_m_s2:g}")

    # ------------------------------------------------------------ commands
    def _command(self, what: str, call: Callable[[Any], Any]) -> Any:
        """One control-interface command whose False return is explained: the safety system stopped
        the arm (ArmStopped), the link dropped (reconnect, then the command once more), or the
        controller refused it (AdapterError)."""
        for attempt in (1, 2):
            try:
                with self._lock:
                    ok = call(self._live().control)
            except RuntimeError as exc:     # ur-rtde raises on a socket that broke mid-call
                ok, error = False, exc
            else:
                error = None
            if ok is not False:
                return ok
            self._explain_stop(what)
            if attempt == 1 and not self._connected():
                self.reconnect()
                continue
            cause = f" ({error})" if error else ""
            with self._lock, contextlib.suppress(RuntimeError):
                if not self._live().control.isProgramRunning():
                    raise AdapterError(f"UR5 {what} returned False: the control script is not running (the RTDE "
                                       f"watchdog stops it after {1 / self.cfg.watchdog_hz:.2f} s without a kick, "
                                       "or a program was started on the pendant); the reset uploads it again")
            raise AdapterError(f"UR5 {what} returned False with the arm free and connected{cause}: is the "
                               "control script running (remote control, no program on the pendant)?")
        raise AssertionError("unreachable")

    def _explain_stop(self, what: str) -> None:
        kind, mode = self._stop()
        if kind is not None:
            raise ArmStopped(f"UR5 {what}: the arm is in a {mode}" + _what_next(kind))

    def _connected(self) -> bool:
        link = self._live()
        with self._lock:
            return bool(link.control.isConnected() and link.receive.isConnected())

    def reconnect(self) -> None:
        link = self._live()
        for _ in range(self.cfg.reconnect_tries):
            with self._lock:
                if (link.receive.isConnected() or link.receive.reconnect()) and \
                   (link.control.isConnected() or link.control.reconnect()):
                    return
            self._sleep(0.5)
        raise AdapterError(f"UR5 at {self.cfg.host}:{RTDE_PORT}: link dropped and {self.cfg.reconnect_tries} "
                           "reconnects failed")

    def move(self, pose: Sequence[float], speed: float | None = None, accel: float | None = None) -> float:
        """A linear move under the limits, watched to its end under the RTDE watchdog; returns its
        duration (wall clock)."""
        speed = self.cfg.speed_m_s if speed is None else speed
        accel = self.cfg.accel_m_s2 if accel is None else accel
        self.check_workspace(pose)
        self._check_speed("moveL", speed, accel)
        if self.dry_run:
            return self._dry("moveL", pose, speed, accel)
        return self._watch("moveL", pose, speed, accel, guarded=False).duration_s

    def descend(self, pose: Sequence[float]) -> Motion:
        """The guarded descent to `pose` at the descent speed (guarded_move)."""
        return self.guarded_move(pose, self.cfg.descent_speed_m_s, "descent")

    def guarded_move(self, pose: Sequence[float], speed: float, what: str = "guarded move",
                     force_n: float | None = None, contact: bool = True) -> Motion:
        """A linear move to `pose` that stops on contact: a descent onto a grasp, or a push.

        With `guard = "tool_contact"` the controller's own contact detection (ur-rtde's
        startContactDetection: URScript tool_contact in a controller thread) stops the move and backs
        off to where the contact began, whatever this process does. With either guard the TCP force
        is read here every `poll_s` and the move stopped with stopL above `force_guard_n`; the loop
        kicks the RTDE watchdog, so a stalled loop stops the program within 1/watchdog_hz s. A
        protective stop on the way is a collision too (the safety system's own force limit); any
        other stop raises.

        `force_n` stops it at that force instead of `force_guard_n` (a press's light touch);
        `contact=False` leaves the controller's contact detection off, for a move that starts in
        contact (a press's sink and drag: tool_contact would stop it at once), the force guard alone
        watching it."""
        self.check_workspace(pose)
        self._check_speed(what, speed, self.cfg.accel_m_s2)
        if self.dry_run:
            return Motion(self._dry(what, pose, speed, self.cfg.accel_m_s2), collided=False, peak_force_n=0.0)
        self._command("zeroFtSensor", lambda ctl: ctl.zeroFtSensor())
        detect = contact and self.guard == "tool_contact"
        if detect:
            # zeros: contacts in the direction the TCP moves, whichever that is (down, or a push's)
            self._command("startContactDetection", lambda ctl: ctl.startContactDetection([0.0] * 6))
        try:
            return self._watch(what, pose, speed, self.cfg.accel_m_s2, guarded=True, force_n=force_n)
        finally:
            if detect and self.link is not None:
                with self._lock, contextlib.suppress(RuntimeError):
                    self.link.control.stopContactDetection()

    def _watch(self, what: str, pose: Sequence[float], speed: float, accel: float, guarded: bool,
               force_n: float | None = None) -> Motion:
        """Send an asynchronous moveL and watch it to its end: each poll kicks the watchdog, reads the
        safety state, the TCP force (guarded), the controller's contact flag and the move's progress
        (getAsyncOperationProgressEx: a new operation id, no longer running)."""
        c = self.cfg
        before = self._progress().operationId()
        start = self._clock()
        self._command(what, lambda ctl: ctl.moveL(list(pose), speed, accel, True))
        distance = math.dist(self.tcp_pose()[:3], pose[:3])
        deadline = start + 2 * move_time((0, 0, 0), (0, 0, distance), speed * c.speed_scale, accel) + 2.0
        if self._keepalive is not None:
            self._keepalive.holding.set()
        try:
            return self._poll(what, pose, guarded, start, deadline, before, force_n)
        except RuntimeError as exc:        # ur-rtde raises on a socket that broke mid-move
            raise AdapterError(f"UR5 {what}: the RTDE link dropped mid-move ({exc}); the controller's watchdog "
                               f"stops the arm within {1 / self.cfg.watchdog_hz:.2f} s") from None
        finally:
            if self._keepalive is not None:
                self._keepalive.holding.clear()

    def _poll(self, what: str, pose: Sequence[float], guarded: bool, start: float, deadline: float,
              before: int, force_n: float | None = None) -> Motion:
        c = self.cfg
        limit = c.force_guard_n if force_n is None else force_n
        peak = 0.0
        while True:
            self._sleep(c.poll_s)
            self._kick()
            if not self._connected():     # no reconnect mid-move: the watchdog has stopped it meanwhile
                raise RuntimeError("isConnected() is false")
            kind, mode = self._stop()
            if kind == "protective" and guarded:
                return Motion(self._clock() - start, collided=True, peak_force_n=peak)
            if kind is not None:
                raise ArmStopped(f"UR5 {what}: the arm is in a {mode}" + _what_next(kind))
            with self._lock:
                control, receive = self._live().control, self._live().receive
                force = math.hypot(*receive.getActualTCPForce()[:3]) if guarded else 0.0
                contact = guarded and self.guard == "tool_contact" and control.readContactDetection()
                status = control.getAsyncOperationProgressEx()
            peak = max(peak, force)
            if guarded and force > limit:
                with self._lock:
                    control.stopL(10.0, False)
                return Motion(self._clock() - start, collided=True, peak_force_n=peak)
            if contact:
                # the controller stopped the move and backs off to where the contact began; it
                # takes the next command once that is done (ur-rtde waits for it to be ready)
                return Motion(self._clock() - start, collided=True, peak_force_n=peak)
            if status.operationId() != before and not status.isAsyncOperationRunning():
                if math.dist(self.tcp_pose()[:3], pose[:3]) <= ARRIVED_M:
                    return Motion(self._clock() - start, collided=False, peak_force_n=peak)
                self._explain_stop(what)
                raise AdapterError(self._ended_short(what, pose))
            if self._clock() > deadline:
                with self._lock:
                    control.stopL(10.0, False)
                raise AdapterError(f"UR5 {what} did not arrive within {deadline - start:.1f} s; stopped")

    def _progress(self) -> Any:
        with self._lock:
            return self._live().control.getAsyncOperationProgressEx()

    def _ended_short(self, what: str, pose: Sequence[float]) -> str:
        with self._lock:
            running = self._live().control.isProgramRunning()
        where = ", ".join(f"{v:.3f}" for v in self.tcp_pose()[:3])
        if not running:
            return (f"UR5 {what} ended at ({where}) m, short of its target: the control script stopped (the RTDE "
                    f"watchdog stops it when no kick arrives within {1 / self.cfg.watchdog_hz:.2f} s, "
                    "world.arm.watchdog_hz); recover() uploads it again")
        return f"UR5 {what} ended at ({where}) m, short of its target, with the arm free: stopped by the controller"

    def _dry(self, what: str, pose: Sequence[float], speed: float, accel: float) -> float:
        """A dry run's motion: checked (workspace, limits) by the caller, logged, not sent; the time
        it would take at the configured limits and speed scale."""
        start = self._pose or list(pose)
        t = move_time(start[:3], pose[:3], speed * self.cfg.speed_scale, accel)
        self.dry_moves.append((what, list(pose), speed))
        log.info("dry run: not sent", command=what, pose=[round(v, 4) for v in pose], speed_m_s=speed,
                 accel_m_s2=accel, would_take_s=round(t, 3))
        self._pose = list(pose)
        return t

    def recover(self) -> None:
        """Clear a protective stop (through the dashboard, once the controller allows it) and upload
        the control script again (also after the RTDE watchdog stopped it); an emergency stop needs
        a person."""
        if self.dry_run:
            return
        kind, mode = self._stop()
        if kind is None:
            with self._lock:
                running = self._live().control.isProgramRunning()
            if not running:
                self._command("reuploadScript", lambda ctl: ctl.reuploadScript())
                self._command("setWatchdog", lambda c: c.setWatchdog(self.cfg.watchdog_hz))
            return
        if kind != "protective":
            raise ArmStopped(f"UR5: {mode}; it cannot be cleared from here" + _what_next(kind))
        wait = self._stopped_at + self.cfg.unlock_after_s - self._clock()
        if wait > 0:
            self._sleep(wait)
        dashboard = self._live().dashboard
        try:      # the dashboard's commands return nothing and raise when the controller refuses
            with self._lock:
                dashboard.closeSafetyPopup()
                dashboard.unlockProtectiveStop()
        except RuntimeError as exc:
            raise ArmStopped(f"UR5 at {self.cfg.host}:{DASHBOARD_PORT}: the protective stop was not unlocked "
                             f"({exc}); clear it on the pendant") from None
        self._stopped_at = None
        if self.stop_state() is not None:
            raise ArmStopped("UR5: the protective stop did not clear; clear it on the pendant")
        self._command("reuploadScript", lambda ctl: ctl.reuploadScript())
        self._command("setWatchdog", lambda c: c.setWatchdog(self.cfg.watchdog_hz))


def _what_next(stop: str) -> str:
    return {
        "protective": "; it is cleared on the way home (reset) 5 s after it happened",
        "emergency": "; release the emergency stop, power on and brake release from the pendant",
        "safeguard": "; close the safeguard (door, light curtain, enabling device, the operational-mode "
                     "selector) to go on",
        "fault": "; see the pendant's log, then power-cycle the controller",
        "recovery": "; a joint is beyond its safety limits: move it back inside from the pendant",
    }[stop]
