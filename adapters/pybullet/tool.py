"""The tool of the simulated cell: a floating body that carries the mounted gripper, held at the
flange by a force-limited constraint (what a UR5-like arm does with its tool), and its motions.

Only contact phases are stepped through physics: the guarded descent from just above what lies under
the fingers, the lift out of the pile and the hold, and a push's straight stroke (at `push_speed_m_s`,
stopped where the horizontal contact force passes `push_force_limit_n`). Free-space moves (home -> above the grasp, back
home, to the place bin) are timed in closed form under the tool's speed and acceleration limits
(motion.py) and done by setting poses, so a motion's duration is simulated time of the whole motion
while the cost is that of contact. The arm misses each target by a seeded random execution error.

The tool acts on the scene (scene.py): it freezes the objects out of the fingers' reach during an
approach (during a push, those out of reach of the whole corridor it sweeps), thaws them before
anything settles, carries what it lifted and puts it down again.
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import pybullet as p

from adapters.base import Gripper
from adapters.core.errors import AdapterError
from adapters.core.values import Motion, PushTarget, ToolTarget
from adapters.pybullet import bodies
from adapters.core.motion import move_time, push_jaw_yaw, trapezoid
from adapters.pybullet.scene import Scene

HOME_XY = (0.0, -0.42)            # beside the pick bin and the table, out of the camera's view
PARK = ((3.0, 3.0, 2.0), (0, 0, 0, 1))  # where unmounted grippers wait
TOOL_MAX_FORCE_N = 400.0           # the arm's constraint on the flange
FREEZE_MARGIN_M = 0.02            # objects this far beyond the open fingers' reach are static during an attempt
START_ABOVE_M = 0.015              # the stepped descent starts this far above what the fingers meet
TRAIL_STEPS = 6                    # the constraint-driven base trails its target by a few steps
PUSH_SETTLE_S = 0.6                # after a push, what it moved is stepped until it moves slower than
PUSH_STILL_M_S = 0.03              # ... this (as after a put-back: at a few cm/s the next frame is as good)
MOVED_M = 0.005                    # a push's truth lists the objects it moved at least this far


class Tool:
    """The mounted gripper on its constraint: mounting, driving, stepping the physics, and the
    approach, lift, place and home motions with the arm's execution error."""

    def __init__(self, wcfg, scene: Scene):
        self.wcfg = wcfg
        self.scene = scene
        self.client: int | None = None
        self.gripper: Gripper | None = None
        self.bodies: dict[str, int] = {}        # gripper name -> body, built once, parked when not mounted
        self.constraint: int | None = None      # the constraint that carries the mounted gripper
        self.pos = (HOME_XY[0], HOME_XY[1], wcfg.home_height_m)   # where the fingertips are
        self.yaw = 0.0
        self.error: list[float] | None = None   # the execution error of the last approach
        self.carried: list[int] = []            # what the last lift carried home
        self.steps = 0
        self._rng = random.Random(1)

    def reseed(self, seed: int) -> None:
        """The execution error's own stream for a new scene: grasps do not shift the pile."""
        self._rng = random.Random(seed * 7919 + 1)

    # ------------------------------------------------------------ mounting
    def mount(self, gripper: Gripper) -> None:
        if self.gripper is not None and self.gripper.body is not None:
            self._park(self.gripper.body)
        name = gripper.name
        if name not in self.bodies:
            self.bodies[name] = gripper.build(self.client, PARK)
        gripper.attach(self.client, self.bodies[name])
        self.gripper = gripper
        if self.constraint is not None:
            p.removeConstraint(self.constraint, physicsClientId=self.client)
        pos, orn = self._palm_pose(self.pos, self.yaw)
        self.constraint = p.createConstraint(gripper.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos,
                                             orn, physicsClientId=self.client)
        p.changeConstraint(self.constraint, pos, orn, maxForce=TOOL_MAX_FORCE_N, physicsClientId=self.client)
        self.teleport(self.pos, self.yaw)

    def _park(self, body: int) -> None:
        p.resetBasePositionAndOrientation(body, *PARK, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        if self.constraint is not None:
            p.removeConstraint(self.constraint, physicsClientId=self.client)
            self.constraint = None
        # a parked body has no constraint: take it out of the dynamics by pinning it
        p.changeDynamics(body, -1, mass=0, physicsClientId=self.client)

    # ------------------------------------------------------------ driving
    def _palm_pose(self, tip_pos, yaw):
        """Palm pose for fingertips at `tip_pos` with jaws closing along table yaw `yaw`."""
        x, y, z = tip_pos
        return (x, y, z + self.gripper.finger_len), bodies.yaw_quaternion(yaw)

    def drive(self, tip_pos, yaw=None) -> None:
        yaw = self.yaw if yaw is None else yaw
        pos, orn = self._palm_pose(tip_pos, yaw)
        p.changeConstraint(self.constraint, pos, orn, maxForce=TOOL_MAX_FORCE_N, physicsClientId=self.client)
        self.pos, self.yaw = tuple(tip_pos), yaw

    def teleport(self, tip_pos, yaw) -> None:
        body = self.gripper.body
        p.changeDynamics(body, -1, mass=0.8, physicsClientId=self.client)
        pos, orn = self._palm_pose(tip_pos, yaw)
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self.drive(tip_pos, yaw)

    def step(self, n: int = 1) -> None:
        g, c = self.gripper, self.client
        for _ in range(n):
            if g is not None:
                g.pre_step()
            p.stepSimulation(physicsClientId=c)
        self.steps += n

    def home_tip(self) -> tuple[float, float, float]:
        return (HOME_XY[0], HOME_XY[1], self.wcfg.home_height_m)

    def _free_move(self, to) -> float:
        return move_time(self.pos, to, self.wcfg.tool_speed_m_s, self.wcfg.tool_accel_m_s2)

    # ------------------------------------------------------------ motions
    def _miss(self, target: ToolTarget) -> tuple[ToolTarget, tuple[float, float, float, float]]:
        """The arm's execution error: where it actually sends the tool for `target`, and the error
        (x, y, yaw, depth) it drew."""
        error = self._draw_error()
        if target.at_height:   # a fixed pick height: no camera depth in it, and the arm's own z is exact
            error = error[:3] + (0.0,)
        target = ToolTarget(target.x_m + error[0], target.y_m + error[1], target.z_m + error[3],
                            (target.yaw_rad + error[2]) % math.pi, target.at_height)
        return target, error

    def _draw_error(self) -> tuple[float, float, float, float]:
        """One draw of the arm's execution error (x, y, yaw, depth) from the tool's seeded stream."""
        w = self.wcfg
        return (self._rng.gauss(0, w.execution_error_m), self._rng.gauss(0, w.execution_error_m),
                self._rng.gauss(0, w.execution_error_rad), self._rng.gauss(0, w.depth_error_m))

    def approach(self, target: ToolTarget) -> tuple[Motion, dict[str, Any]]:
        """Free space to above the (missed) target, then the guarded descent; returns the motion and
        its ground truth (what the force guard stopped on, if it did)."""
        w = self.wcfg
        target, error = self._miss(target)
        below = 0.0 if target.at_height else w.insertion_m
        tip_z = max(target.z_m - below, w.floor_clearance_m)
        above = (target.x_m, target.y_m, max(tip_z + 0.10, self.scene.wall_h + 0.10))
        t = self._free_move(above)
        self.carried = []
        self.error = [round(e, 5) for e in error]
        # free space down to just above the highest thing under the open fingers
        half = self.gripper.profile.stroke_m / 2 + self.gripper.geom.thickness
        start_z = max(tip_z, min(above[2], self._highest_under(target.x_m, target.y_m, target.yaw_rad, half) + START_ABOVE_M))
        self.gripper.reset()
        self.scene.freeze_far_from(target.x_m, target.y_m, self._reach())
        self.teleport((above[0], above[1], start_z), target.yaw_rad)
        t += move_time(above, self.pos, w.descent_speed_m_s, w.tool_accel_m_s2)
        z, force, down_s, peak = self._descend(target.x_m, target.y_m, start_z, tip_z, w.collision_force_n,
                                               w.descent_speed_m_s)
        t += down_s
        if force > w.collision_force_n:
            truth = {"collision_force_n": round(force, 2), "tip_z_m": round(z, 4), "execution_error": self.error}
            return Motion(t, collided=True, peak_force_n=peak), truth
        for _ in range(TRAIL_STEPS):   # the constraint-driven base trails its target by a few steps
            self.step(1)
            t += w.time_step_s
            peak = max(peak, self._tool_force())
        return Motion(t, collided=False, peak_force_n=peak), {}

    def push(self, target: PushTarget) -> tuple[Motion, dict[str, Any]]:
        """A straight push with the fingers as they are (the cycle closed them): the free move to
        above the (missed) start, the guarded descent to the push height, the stepped push along the
        (missed) direction under the horizontal force guard, the free rise and the move home, the
        fingers kept as they are. The jaws close across the push (push_jaw_yaw). A press push
        (`target.press`) descends at the push speed until the press force, sinks `press_depth_m` and
        drags at that height under the same guard. Returns the motion and its ground truth: what
        moved and how far, what left the bin, where the tool stopped (and, pressing, where and how
        hard it pressed)."""
        w, scene = self.wcfg, self.scene
        scene.thaw()
        # the arm's execution error on the start and the direction; the push height is a commanded
        # z (no camera depth in it, and the arm's own z is exact), as a fixed pick height is
        ex, ey, eyaw, _ = self._draw_error()
        self.error = [round(ex, 5), round(ey, 5), round(eyaw, 5), 0.0]
        self.carried = []
        x, y = target.x_m + ex, target.y_m + ey
        direction = (target.yaw_rad + eyaw) % (2 * math.pi)
        c, s = math.cos(direction), math.sin(direction)
        jaw = push_jaw_yaw(direction)
        z = max(target.z_m, w.floor_clearance_m)
        length = max(0.0, target.length_m)
        end = (x + length * c, y + length * s)
        before = scene.planar()
        inside_before = {b for b in before if scene.in_bin(b)}
        left_before = len(scene.left_workspace)
        above = (x, y, max(z + 0.10, scene.wall_h + 0.10))
        t = self._free_move(above)
        # free space down to just above the highest thing under the fingers as they are
        start_z = max(z, min(above[2], self._highest_under(x, y, jaw, self._span_along() / 2) + START_ABOVE_M))
        # nothing the push may move is frozen: the corridor the fingers sweep, widened by the largest
        # object (what they push can move a neighbour that far beside them)
        scene.freeze_far_from_segment((x, y), end, self._closed_reach() + scene.largest_extent() + FREEZE_MARGIN_M)
        self.teleport((x, y, start_z), jaw)
        t += move_time(above, self.pos, w.descent_speed_m_s, w.tool_accel_m_s2)
        dt = w.time_step_s
        stopped_by, stop_force, pushed = None, 0.0, 0.0
        pressed_at, press_force = None, 0.0
        if target.press:
            # press and drag: down onto the object's top until the light press force, then a few mm
            # lower (the skin and the object stay loaded through the drag); the floor clearance
            # reached without contact leaves a push along the floor
            zz, force, dt_down, peak = self._descend(x, y, start_z, z, w.press_force_n, w.push_speed_m_s)
            t += dt_down
            if force > w.press_force_n:
                pressed_at, press_force = zz, force
                low = max(z, zz - w.press_depth_m)
                while zz > low:
                    zz = max(low, zz - w.push_speed_m_s * dt)
                    self.drive((x, y, zz))
                    self.step(1)
                    t += dt
                    peak = max(peak, self._tool_force())
                z = zz
        else:
            zz, force, dt_down, peak = self._descend(x, y, start_z, z, w.collision_force_n, w.descent_speed_m_s)
            t += dt_down
        if force > w.collision_force_n:
            stopped_by, stop_force = "descent", force
        if stopped_by is None:
            for _ in range(TRAIL_STEPS):
                self.step(1)
                t += dt
            # the straight push (or drag), stepped at the push speed under the arm's acceleration
            # limit; the horizontal force guard also stops a drag that jams against a wall
            for along in trapezoid(length, w.push_speed_m_s, w.tool_accel_m_s2, dt) if length > 0 else []:
                self.drive((x + along * c, y + along * s, z))
                self.step(1)
                t += dt
                force = self._push_force()
                peak = max(peak, force)
                if force > w.push_force_limit_n:
                    stopped_by, stop_force = "push", force
                    break
                pushed = along
            else:
                for _ in range(TRAIL_STEPS):
                    self.step(1)
                    t += dt
        stopped_at = self._tip_now()
        # up out of the corridor (free space), then what moved comes to rest while the arm goes home
        up = (self.pos[0], self.pos[1], above[2])
        t += self._free_move(up)
        self.teleport(up, jaw)
        scene.thaw()
        scene.settle(PUSH_SETTLE_S, still_m_s=PUSH_STILL_M_S)
        home = self.home_tip()
        t += self._free_move(home)
        self.teleport(home, 0.0)
        scene.sweep(self.held)
        names = scene.objects
        after = scene.planar()
        moved = [{"name": names[b].name, "moved_m": round(math.dist(xy, after[b]), 4)}
                 for b, xy in before.items() if b in after and math.dist(xy, after[b]) >= MOVED_M]
        left = scene.left_workspace[left_before:]
        # what left the workspace was swept out of the scene; what rests outside the bin's floor
        # still (on a wall's rim) has left the pick bin too
        outside = [names[b].name for b in after if b in inside_before and not scene.in_bin(b)]
        truth = {"push": True, "holding": False, "execution_error": self.error,
                 "start": [round(x, 4), round(y, 4), round(z, 4)], "direction_rad": round(direction, 5),
                 "length_m": round(length, 4), "pushed_m": round(pushed, 4), "stopped_by": stopped_by,
                 "stopped_at": [round(v, 4) for v in stopped_at], "moved": moved, "left_bin": list(left),
                 "left_pick_bin": bool(left) or bool(outside)}
        if target.press:
            truth.update(press=True, pressed_at_z_m=None if pressed_at is None else round(pressed_at, 4),
                         press_force_n=round(press_force, 2))
        if stopped_by is not None:
            truth["collision_force_n"] = round(stop_force, 2)
        return Motion(t, collided=stopped_by is not None, peak_force_n=peak), truth

    def _descend(self, x: float, y: float, start_z: float, z: float, stop_n: float,
                 speed: float) -> tuple[float, float, float, float]:
        """The stepped guarded descent from `start_z` to `z` at `speed`, stopped where the upward
        force passes `stop_n`: (where it ended, the force there, its duration, the peak force)."""
        w = self.wcfg
        zz, t, peak, force = start_z, 0.0, 0.0, 0.0
        while True:
            zz = max(z, zz - speed * w.time_step_s)
            self.drive((x, y, zz))
            self.step(1)
            t += w.time_step_s
            force = self._tool_force()
            peak = max(peak, force)
            if force > stop_n or zz <= z:
                return zz, force, t, peak

    def _span_along(self) -> float:
        """Outer extent of the fingers as they are along the closing direction (the opening the
        jaws report plus a finger's thickness on each side)."""
        return self.gripper.width() + 2 * self.gripper.geom.thickness

    def _span_across(self) -> float:
        """Extent of the fingers across the closing direction (all the fingers of a side)."""
        g = self.gripper.geom
        return max(g.finger_offsets) - min(g.finger_offsets) + g.finger_width

    def _closed_reach(self) -> float:
        """Half the diagonal of the fingers' footprint as they are: what they can touch from their centre."""
        return 0.5 * math.hypot(self._span_along(), self._span_across())

    def _tip_now(self) -> tuple[float, float, float]:
        """Where the fingertips are (the palm's actual pose: the constraint trails its target)."""
        pos, _ = p.getBasePositionAndOrientation(self.gripper.body, physicsClientId=self.client)
        return (pos[0], pos[1], pos[2] - self.gripper.finger_len)

    def _push_force(self) -> float:
        """Horizontal resultant of the contact forces on the tool (what the arm's force sensor feels
        against a push): an object's resistance, a bin wall's."""
        fx = fy = 0.0
        for pt in p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client):
            fx += pt[9] * pt[7][0]
            fy += pt[9] * pt[7][1]
        return math.hypot(fx, fy)

    def _reach(self) -> float:
        """How far from the grasp point the open fingers can move anything, plus FREEZE_MARGIN_M."""
        return self.gripper.profile.stroke_m / 2 + self.gripper.geom.thickness + FREEZE_MARGIN_M

    def _highest_under(self, x0: float, y0: float, yaw: float, half: float) -> float:
        """Top of what lies under the fingers' footprint, `half` either side of (x0, y0) along the
        closing direction `yaw` (ray tests: free space needs no physics)."""
        g = self.gripper
        across = g.profile.finger_width_m / 2 + 0.005
        c, s = math.cos(yaw), math.sin(yaw)
        starts, ends = [], []
        for a in np.linspace(-half, half, 9):
            for b in (-across, 0.0, across):
                x, y = x0 + a * c - b * s, y0 + a * s + b * c
                starts.append((x, y, 0.6))
                ends.append((x, y, -0.01))
        hits = p.rayTestBatch(starts, ends, physicsClientId=self.client)
        return max((h[3][2] for h in hits if h[0] >= 0 and h[0] != g.body), default=0.0)

    def _tool_force(self) -> float:
        """Upward force of contacts on the tool (what the arm's force sensor feels during descent)."""
        pts = p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client)
        return sum(pt[9] * pt[7][2] for pt in pts)

    def lift(self) -> tuple[Motion, dict[str, Any]]:
        """Stepped lift and hold, then the closed-form move home: the tool is set at home carrying
        what rose with it (`_lifted`). Returns the motion and its ground truth."""
        w = self.wcfg
        x, y, z0 = self.pos
        grasped = self._touching_objects()
        before = {b: self.scene.z(b) for b in self.scene.objects}
        profile = trapezoid(w.lift_m, w.tool_speed_m_s, w.tool_accel_m_s2, w.time_step_s)
        # the first stepped_lift_m (the acceleration and the pull out of the pile) is stepped, then
        # the hold; the rest of the lift is free space, timed and done with the move home
        stepped = [dz for dz in profile if dz <= w.stepped_lift_m] or profile[:1]
        for dz in stepped:
            self.drive((x, y, z0 + dz))
            self.step(1)
        hold = int(round(w.hold_s / w.time_step_s))
        self.step(hold)
        t = (len(profile) + hold) * w.time_step_s
        home = self.home_tip()
        t += self._free_move(home)
        carried = self._lifted(before, 0.5 * stepped[-1])
        self._carry(carried, home)
        self.carried = carried
        names = self.scene.objects
        truth = {"held": [names[b].name for b in carried], "holding": bool(carried),
                 "touched_at_close": [names[b].name for b in grasped], "execution_error": self.error}
        return Motion(t), truth

    def _lifted(self, before: dict[int, float], rise_m: float) -> list[int]:
        """What the lift carried: bodies that rose by `rise_m` or more and touch the gripper or
        another such body. A body rubbing against a neighbour while it hangs in the fingers is
        carried (`held` would not count it until it hangs free)."""
        g = self.gripper.body
        objects = self.scene.objects
        risen = {b for b, z in before.items() if b in objects and self.scene.z(b) - z >= rise_m}
        carried, frontier = set(), [g]
        while frontier:
            body = frontier.pop()
            for pt in p.getContactPoints(bodyA=body, physicsClientId=self.client):
                other = pt[2]
                if other in risen and other not in carried:
                    carried.add(other)
                    frontier.append(other)
        return sorted(carried)

    def _carry(self, carried: list[int], tip) -> None:
        """Translate the gripper and what it carries to fingertips at `tip` (yaw kept)."""
        c = self.client
        shift = np.subtract(tip, self.pos)
        for b in carried:
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=c)
            p.resetBasePositionAndOrientation(b, np.add(pos, shift).tolist(), orn, physicsClientId=c)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        pos, orn = p.getBasePositionAndOrientation(self.gripper.body, physicsClientId=c)
        p.resetBasePositionAndOrientation(self.gripper.body, np.add(pos, shift).tolist(), orn, physicsClientId=c)
        p.resetBaseVelocity(self.gripper.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        self.drive(tuple(tip))

    def held(self) -> list[int]:
        """Objects supported by the gripper alone: touching it, and touching nothing but it and each
        other (physics, read for the transport and as ground truth; the label never sees it)."""
        if self.gripper is None or self.gripper.body is None:
            return []
        c, g = self.client, self.gripper.body
        touching = {pt[2] for pt in p.getContactPoints(bodyA=g, physicsClientId=c)} & set(self.scene.objects)
        held = set(touching)
        changed = True
        while changed:   # drop any body that also rests on something outside the held group
            changed = False
            for b in sorted(held):
                others = {pt[2] for pt in p.getContactPoints(bodyA=b, physicsClientId=c)}
                if others - held - {g}:
                    held.discard(b)
                    changed = True
        return sorted(held)

    def _touching_objects(self) -> list[int]:
        pts = p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client)
        return sorted({pt[2] for pt in pts} & set(self.scene.objects))

    def _touching(self) -> bool:
        return bool(p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client))

    def release_held(self) -> None:
        """Open the fingers where the tool is and let what falls come to rest."""
        scene = self.scene
        scene.thaw()
        if self.gripper is None:
            return
        held = self.held()
        self.gripper.open_jaws()
        if held or self._touching():
            self.step(int(0.15 / self.wcfg.time_step_s))
        self.gripper.reset()
        scene.settle(0.6, still_m_s=0.03)   # as after a put-back: at a few cm/s the next frame is as good
        for body in self._touching_objects():
            if not scene.in_bin(body):
                # wedged between the fully open fingers (a toy longer than the stroke): a cell's
                # operator takes it off; it counts as having left the workspace
                scene.leave_workspace(body)
        scene.sweep(self.held)

    def place(self, mode: str) -> Motion:
        """Take what the tool holds to the place bin ("bin": out of the scene) or put it back at a
        random spot in the pick bin ("back"), then home."""
        scene = self.scene
        scene.thaw()
        w = self.wcfg
        # what the lift carried home: nothing has stepped since the carry put it there, so it is all
        # still with the tool, even where it hangs over the bin's footprint (home is beside the bin,
        # and a box held by its end reaches over the wall: at home height it read as `in_bin`, was
        # left hanging and counted as an object still to pick). The contacts are refreshed after
        # the carry's teleport for what else `held` finds.
        p.performCollisionDetection(physicsClientId=self.client)
        held = sorted(set(self.held()) | {b for b in self.carried if b in scene.objects})
        home = self.home_tip()
        if mode == "bin":
            dest = scene.drop_in_place_bin(held)
        elif mode == "back":
            dest = scene.put_back(held)
        else:
            raise AdapterError(f"place mode '{mode}'; allowed: bin, back")
        t = move_time(home, dest, w.tool_speed_m_s, w.tool_accel_m_s2) * 2 + 0.5
        self.gripper.reset()
        self.teleport(home, 0.0)
        if mode == "back" and held:
            # a toy put back can roll on for a second; at a few cm/s the next frame is as good
            scene.settle(0.6, still_m_s=0.03)
        scene.sweep(self.held)
        return Motion(t)

    def home(self) -> Motion:
        self.scene.thaw()
        home = self.home_tip()
        t = self._free_move(home)
        if self._touching():
            self.release_held()
        self.gripper.reset()
        self.teleport(home, 0.0)
        return Motion(t)
