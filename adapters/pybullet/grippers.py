"""RG6, Omni2 and Omni4 on the simulated cell: one RG6-like body each, built from gripper_urdf.

The jaws are prismatic joints driven by velocity motors whose force limit is the grip force: a jaw
that meets resistance stalls at that force, as the RG6's force-limited close does. The soft fingers
are passive chains, straight at rest: each joint is a spring-damper applied as a torque every step
(the joint motor is switched off first), and the distal joints are geared to the root joint with a
negative ratio so a finger pushed outwards at its middle curls its tip inwards (the Fin Ray effect).
A soft finger landing on its tip buckles: its axial joint gives at BUCKLING_N.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pybullet as p

from adapters.base import Gripper
from adapters.core.profiles import PROFILES, check_finger_config
from adapters.core.values import Grip
from adapters.gripper_config import GripperConfig
from adapters.pybullet.gripper_urdf import SEGMENTS, geometry, urdf

CLOSE_SPEED_M_S = 0.12     # per jaw (RG6: about 0.1-0.15 m/s)
OPEN_FORCE_N = 80.0
MAX_CLOSE_S = 1.2
STALL_STEPS = 12
STALL_M = 0.002   # ... the opening changing by less than this over STALL_STEPS steps is a stall
AIR_MARGIN_M = 0.008   # the stepped close starts this far from the nearest thing in front of a jaw
# Springs of the soft fingers, N m / rad and N m s / rad. The root carries the load; the distal
# joints follow it through the gear constraints (CURL is their ratio to the root).
ROOT_K, DISTAL_K, JOINT_D = 4.0, 1.5, 0.002
CURL = 0.6
# Most torque the gear coupling transmits, N m.
GEAR_MAX_NM = 3.0
# A soft finger loaded along its length carries up to its buckling load, then folds at about that
# load until it is solid (AXIAL_TRAVEL_M): the axial joint is a motor holding 0 with this force
# limit, N per finger. The rigid-finger column transmits everything to the arm's protective stop.
BUCKLING_N = 30.0


class PybulletGripper(Gripper):
    def __init__(self, cfg: GripperConfig, world, name: str):
        self.profile = PROFILES[check_finger_config(name, "gripper.type")]
        self.geom = geometry(self.profile)
        self.world = world
        self.wcfg = world.wcfg  # friction, skin stiffness and time step are the world's
        self.body: int | None = None
        self.client: int | None = None
        self.jaws: list[int] = []
        self.roots: list[int] = []       # root joint of each soft finger
        self.distal: list[int] = []      # the other soft joints
        self.axial: list[int] = []       # each soft finger's axial (buckling) joint
        self._force = self.profile.default_force_n
        self._closed = False

    @property
    def finger_len(self) -> float:
        return self.geom.finger_len

    # ------------------------------------------------------------ building (called by the world)
    def build(self, client: int, park) -> int:
        """Load this configuration's body on `client` at pose `park`; returns its id."""
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix=f"graspcell_{self.name}_")
        with os.fdopen(fd, "w") as fh:
            fh.write(urdf(self.profile))
        try:
            body = p.loadURDF(path, park[0], park[1], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        finally:
            os.unlink(path)
        if self.profile.soft:
            self._gear(client, body, _joint_names(client, body))
        return body

    def attach(self, client: int, body: int) -> None:
        """Bind to a body built by `build` (possibly by another instance of the same configuration)."""
        self.client, self.body = client, body
        names = _joint_names(client, body)
        self.jaws = [names["jaw_l"], names["jaw_r"]]
        self.jaw_links = [_below(client, body, jaw) for jaw in self.jaws]
        self.roots = [j for n, j in names.items() if n.endswith("_0") and n.startswith("f")]
        self.distal = [j for n, j in names.items() if n.startswith("f") and not n.endswith("_0")]
        self.axial = [j for n, j in names.items() if n.startswith("ax_")]
        friction = self.wcfg.soft_finger_friction if self.profile.soft else self.wcfg.finger_friction
        soft_links = set(self.roots + self.distal)
        for link in range(-1, len(names)):
            kw = {}
            if link in soft_links:
                k = self.wcfg.soft_finger_stiffness
                kw = {"contactStiffness": k, "contactDamping": 0.02 * k}
            p.changeDynamics(body, link, lateralFriction=friction, frictionAnchor=1, physicsClientId=client, **kw)
        if self.profile.soft:
            p.setJointMotorControlArray(body, self.roots + self.distal, p.VELOCITY_CONTROL,
                                        forces=[0.0] * (len(self.roots) + len(self.distal)), physicsClientId=client)
            p.setJointMotorControlArray(body, self.axial, p.POSITION_CONTROL, targetPositions=[0.0] * len(self.axial),
                                        forces=[BUCKLING_N] * len(self.axial), physicsClientId=client)
        self.reset()

    def _gear(self, client: int, body: int, names: dict[str, int]) -> None:
        # want q_child = -CURL * q_root; pybullet's gear holds q_a = -ratio * q_b (a: root, b: child)
        for name, root in names.items():
            if not (name.startswith("f") and name.endswith("_0")):
                continue
            stem = name[:-2]
            for k in range(1, SEGMENTS):
                child = names[f"{stem}_{k}"]
                c = p.createConstraint(body, root, body, child, p.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0],
                                       physicsClientId=client)
                p.changeConstraint(c, gearRatio=1.0 / CURL, maxForce=GEAR_MAX_NM, erp=0.2, physicsClientId=client)

    def reset(self) -> None:
        """Fingers straight and fully open, at once (free space: nothing to simulate)."""
        c, b = self.client, self.body
        for j in self.jaws + self.distal + self.axial:
            p.resetJointState(b, j, 0.0, 0.0, physicsClientId=c)
        for j in self.roots:
            p.resetJointState(b, j, 0.0, 0.0, physicsClientId=c)
        self._drive(-CLOSE_SPEED_M_S, OPEN_FORCE_N)
        self._closed = False

    def _drive(self, speed: float, force: float) -> None:
        p.setJointMotorControlArray(self.body, self.jaws, p.VELOCITY_CONTROL, targetVelocities=[speed] * 2,
                                    forces=[force] * 2, physicsClientId=self.client)

    def pre_step(self) -> None:
        """Spring-damper torques of the passive soft joints; call before every physics step."""
        if not self.profile.soft:
            return
        joints = self.roots + self.distal
        states = p.getJointStates(self.body, joints, physicsClientId=self.client)
        n = len(self.roots)
        torques = [-(ROOT_K if i < n else DISTAL_K) * q - JOINT_D * qd
                   for i, (q, qd, *_) in enumerate(states)]
        p.setJointMotorControlArray(self.body, joints, p.TORQUE_CONTROL, forces=torques, physicsClientId=self.client)

    # ------------------------------------------------------------ Gripper
    def grip(self, force_n: float) -> Grip:
        self._force = force_n
        free_s = self._close_through_air()
        self._drive(CLOSE_SPEED_M_S, force_n)
        self._closed = True
        dt = self.wcfg.time_step_s
        steps = 0
        widths = [self.width()]
        while steps * dt < MAX_CLOSE_S:
            self.world.step(1)
            steps += 1
            widths.append(self.width())
            if widths[-1] <= self.profile.min_width_m + 1e-4:
                break
            # stalled: the opening changed by less than STALL_M over the last STALL_STEPS steps (closing under
            # 4 cm/s): the motor goes on squeezing at its force limit through the lift, so the creep
            # of a compliant toy need not be stepped here
            if steps > 2 * STALL_STEPS and widths[-STALL_STEPS - 1] - widths[-1] < STALL_M:
                break
        return Grip(self.width(), free_s + steps * dt + self.wcfg.grip_dwell_s, self.has_object())

    def _close_through_air(self) -> float:
        """Move each jaw at once over the part of its close that meets nothing, as the free-space
        moves of the arm are: ray tests across the gap find the nearest thing in front of the jaw
        (anything, the gripper's own bent fingers included), and it stops AIR_MARGIN_M short of
        it. Returns the simulated time the longer travel takes at the closing speed."""
        c, g, prof = self.client, self.geom, self.profile
        pos, orn = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        half = prof.stroke_m / 2 - 0.001
        across = [y + d for y in g.finger_offsets for d in (-0.4 * g.finger_width, 0.0, 0.4 * g.finger_width)]
        local_starts, local_ends = [], []
        for sign in (-1, 1):
            for y in across:
                for z in np.linspace(-g.finger_len + 0.004, -0.006, 5):
                    local_starts.append((sign * half, y, z))
                    local_ends.append((-sign * half, y, z))
        starts = (np.asarray(local_starts) @ rot.T + pos).tolist()
        ends = (np.asarray(local_ends) @ rot.T + pos).tolist()
        hits = p.rayTestBatch(starts, ends, physicsClientId=c)
        per_side = len(hits) // 2   # the first half starts at the left jaw (self.jaws[0])
        longest = 0.0
        for jaw, blocked, side in zip(self.jaws, self._blocked_jaws(rot), (hits[:per_side], hits[per_side:])):
            if blocked:
                # a ray that starts inside a body does not see it: a finger that came down against (or
                # into the edge of) what lies ahead of it has no air to jump across, and closes stepped
                continue
            nearest = min((h[2] for h in side if h[0] >= 0), default=1.0) * 2 * half
            travel = min(nearest - AIR_MARGIN_M, (prof.stroke_m - prof.min_width_m) / 2)
            if travel > 0:
                p.resetJointState(self.body, jaw, travel, CLOSE_SPEED_M_S, physicsClientId=c)
                longest = max(longest, travel)
        return longest / CLOSE_SPEED_M_S

    def _blocked_jaws(self, rot: np.ndarray) -> list[bool]:
        """Per jaw (as `self.jaws`), whether its finger touches a body ahead of it, on the side it
        closes towards: a contact whose normal, from that body to the finger, points against the
        jaw's closing direction (+/- the gripper's x axis, `rot`'s first column)."""
        contacts = [pt for pt in p.getContactPoints(bodyA=self.body, physicsClientId=self.client)
                    if pt[2] != self.body]
        return [any(pt[3] in links and float(np.dot(pt[7], inward)) < -0.5 for pt in contacts)
                for links, inward in zip(self.jaw_links, (rot[:, 0], -rot[:, 0]))]

    def release(self) -> float:
        self.world.release_held()
        return self.width()

    def width(self) -> float:
        states = p.getJointStates(self.body, self.jaws, physicsClientId=self.client)
        return max(self.profile.min_width_m, self.profile.stroke_m - sum(q for q, *_ in states))

    def has_object(self) -> bool:
        return self._closed and self.width() > self.profile.min_width_m + 0.002

    def bending(self) -> list[float]:
        """Root joint angle of each soft finger, radians (positive: bent outwards); [] for rigid."""
        if not self.roots:
            return []
        return [q for q, *_ in p.getJointStates(self.body, self.roots, physicsClientId=self.client)]

    def axial_compression(self) -> list[float]:
        """How far each soft finger has given along its length, metres; [] for rigid."""
        return [q for q, *_ in p.getJointStates(self.body, self.axial, physicsClientId=self.client)]

    def tip_deflection(self) -> float:
        """Largest absolute soft joint angle, radians (the fingers are straight at rest; 0 for rigid)."""
        joints = self.roots + self.distal
        if not joints:
            return 0.0
        return max(abs(q) for q, *_ in p.getJointStates(self.body, joints, physicsClientId=self.client))

    def open_jaws(self) -> None:
        self._drive(-CLOSE_SPEED_M_S, OPEN_FORCE_N)
        self._closed = False


def _below(client: int, body: int, joint: int) -> frozenset[int]:
    """The links moved by `joint`: its own and every link hanging from it (link index = joint index)."""
    parents = {j: p.getJointInfo(body, j, physicsClientId=client)[16] for j in range(p.getNumJoints(body, physicsClientId=client))}
    out, frontier = {joint}, [joint]
    while frontier:
        top = frontier.pop()
        for child, parent in parents.items():
            if parent == top and child not in out:
                out.add(child)
                frontier.append(child)
    return frozenset(out)


def _joint_names(client: int, body: int) -> dict[str, int]:
    return {p.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
            for j in range(p.getNumJoints(body, physicsClientId=client))}

