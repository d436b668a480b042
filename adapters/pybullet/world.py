"""The simulated cell: table, white pick bin, blue place bin, overhead D435-like camera, a floating
tool that carries the mounted gripper, and a seeded pile of objects.

Only contact phases are stepped through physics: the guarded descent from just above what lies under
the fingers, the close, the lift and the hold. Free-space moves (home -> above the grasp, back home,
to the place bin) are timed in closed form under the tool's speed and acceleration limits and done
by setting poses, so t_e is simulated time of the whole motion while the cost is that of contact.

    world = PybulletWorld(cfg); world.open(); world.mount(gripper); world.new_scene(seed=3)
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import pybullet as p

from adapters.core.values import Motion, Observation, ToolTarget

from adapters.base import Gripper, World
from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.pybullet import bodies
from adapters.pybullet.motion import move_time, trapezoid
from adapters.pybullet.objects import ObjectSpec, resolve_set, set_members
from adapters.pybullet.render import Renderer
from adapters.core.errors import AdapterError

HOME_XY = (0.0, -0.42)            # beside the pick bin and the table, out of the camera's view
PARK = ((3.0, 3.0, 2.0), (0, 0, 0, 1))  # where unmounted grippers wait
TOOL_MAX_FORCE_N = 400.0           # the arm's constraint on the flange
WALL_CLEARANCE_M = 0.015          # least kept between an open finger and a bin wall
WALL_CLEARANCE_SIGMAS = 1.5       # ... or this many standard deviations of the arm's position error
FREEZE_MARGIN_M = 0.02            # objects this far beyond the open fingers' reach are static during an attempt
FLOOR_EDGE_M = 0.005              # the bin region stops this far inside the walls (bin_region)
START_ABOVE_M = 0.015              # the stepped descent starts this far above what the fingers meet


class PybulletWorld(World):
    backend = "pybullet"

    def __init__(self, cfg):
        self.cfg = cfg
        self.wcfg = cfg.world
        self.specs: list[ObjectSpec] = resolve_set(cfg.task.objects)  # a bad path fails here, before pybullet
        self.num_objects = cfg.task.num_objects
        k = Intrinsics.d435().scaled(cfg.camera.width, cfg.camera.height)
        self.camera = CameraModel(k, overhead_pose(cfg.camera.height_m))
        self.client: int | None = None
        self.gripper: Gripper | None = None
        self._bodies: dict[str, int] = {}       # gripper name -> body, built once, parked when not mounted
        self._tool: int | None = None           # the constraint that carries the mounted gripper
        self.objects: dict[int, ObjectSpec] = {}
        self._rng = random.Random(0)
        self._exec_rng = random.Random(1)
        self._frame = 0
        self._tool_pos = (HOME_XY[0], HOME_XY[1], self.wcfg.home_height_m)
        self._yaw = 0.0
        self._truth: dict[str, Any] = {}
        self._left_workspace: list[str] = []
        self._frozen: dict[int, tuple[float, tuple]] = {}   # body -> (mass, local inertia) while frozen
        self._carried: list[int] = []                         # what the last lift carried home
        self.steps = 0

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self.client is not None:
            return
        w = self.wcfg
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.renderer = Renderer(c, w.renderer, w.shadows)   # EGL must load before any body exists
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=w.time_step_s, numSolverIterations=w.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        bodies.build_table(c)
        self.pick_bin = bodies.build_bin(c, (0.0, 0.0), (0.97, 0.97, 0.97), w.bin_friction)
        self.place_bin = bodies.build_bin(c, bodies.PLACE_BIN_XY, (0.15, 0.3, 0.85), w.bin_friction)
        self.factory = bodies.BodyFactory(c, w.object_friction)

    def close(self) -> None:
        if self.client is not None:
            p.disconnect(self.client)
            self.client = None
            self._bodies.clear()
            self.objects.clear()

    # ------------------------------------------------------------ the tool
    def mount(self, gripper: Gripper) -> None:
        if self.client is None:
            self.open()
        if self.gripper is not None and self.gripper.body is not None:
            self._park(self.gripper.body)
        name = gripper.name
        if name not in self._bodies:
            self._bodies[name] = gripper.build(self.client, PARK)
        gripper.attach(self.client, self._bodies[name])
        self.gripper = gripper
        if self._tool is not None:
            p.removeConstraint(self._tool, physicsClientId=self.client)
        pos, orn = self._palm_pose(self._tool_pos, self._yaw)
        self._tool = p.createConstraint(gripper.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], pos, orn,
                                        physicsClientId=self.client)
        p.changeConstraint(self._tool, pos, orn, maxForce=TOOL_MAX_FORCE_N, physicsClientId=self.client)
        self._teleport(self._tool_pos, self._yaw)

    def _park(self, body: int) -> None:
        p.resetBasePositionAndOrientation(body, *PARK, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        if self._tool is not None:
            p.removeConstraint(self._tool, physicsClientId=self.client)
            self._tool = None
        # a parked body has no constraint: take it out of the dynamics by pinning it
        p.changeDynamics(body, -1, mass=0, physicsClientId=self.client)

    def _palm_pose(self, tip_pos, yaw):
        """Palm pose for fingertips at `tip_pos` with jaws closing along table yaw `yaw`."""
        x, y, z = tip_pos
        return (x, y, z + self.gripper.finger_len), bodies.yaw_quaternion(yaw)

    def _drive(self, tip_pos, yaw=None) -> None:
        yaw = self._yaw if yaw is None else yaw
        pos, orn = self._palm_pose(tip_pos, yaw)
        p.changeConstraint(self._tool, pos, orn, maxForce=TOOL_MAX_FORCE_N, physicsClientId=self.client)
        self._tool_pos, self._yaw = tuple(tip_pos), yaw

    def _teleport(self, tip_pos, yaw) -> None:
        body = self.gripper.body
        p.changeDynamics(body, -1, mass=0.8, physicsClientId=self.client)
        pos, orn = self._palm_pose(tip_pos, yaw)
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self._drive(tip_pos, yaw)

    def step(self, n: int = 1) -> None:
        g, c = self.gripper, self.client
        for _ in range(n):
            if g is not None:
                g.pre_step()
            p.stepSimulation(physicsClientId=c)
        self.steps += n

    def _home_tip(self) -> tuple[float, float, float]:
        return (HOME_XY[0], HOME_XY[1], self.wcfg.home_height_m)

    def _free_move(self, to) -> float:
        return move_time(self._tool_pos, to, self.wcfg.tool_speed_m_s, self.wcfg.tool_accel_m_s2)

    # ------------------------------------------------------------ scenes
    def new_scene(self, seed: int) -> int:
        self._clear_objects()
        self._rng = random.Random(seed)
        self._exec_rng = random.Random(seed * 7919 + 1)   # its own stream: grasps do not shift the pile
        rng = self._rng
        pool = list(self.specs)
        if len(pool) >= self.num_objects:
            chosen = rng.sample(pool, self.num_objects)
        else:
            chosen = [rng.choice(pool) for _ in range(self.num_objects)]
        ix, iy = bodies.BIN_INNER[0] / 2 - 0.06, bodies.BIN_INNER[1] / 2 - 0.06
        z = self.wcfg.drop_height_m
        for spec in chosen:
            pos = (rng.uniform(-ix, ix), rng.uniform(-iy, iy), z)
            orn = p.getQuaternionFromEuler([rng.uniform(0, 2 * math.pi) for _ in range(3)])
            body = self.factory.create(spec, pos, orn)
            self.objects[body] = spec
            z += 2 * max(spec.half_extents()) + 0.01
        self._settle(self.wcfg.settle_s + 0.1 * len(chosen))
        self._left_workspace = []
        self._sweep()
        self._truth = {}
        return self.objects_left()

    def _clear_objects(self) -> None:
        self._frozen.clear()
        for body in list(self.objects):
            p.removeBody(body, physicsClientId=self.client)
        self.objects.clear()

    def _settle(self, max_s: float, still_m_s: float = 0.01) -> float:
        """Step until every object moves slower than `still_m_s` (or `max_s`); returns the simulated time."""
        dt, t = self.wcfg.time_step_s, 0.0
        while t < max_s:
            self.step(12)
            t += 12 * dt
            if all(np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client)[0]) < still_m_s
                   for b in self.objects):
                break
        return t

    def _in_bin(self, body: int) -> bool:
        (x, y, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        ix, iy = bodies.BIN_INNER[0] / 2 + 0.01, bodies.BIN_INNER[1] / 2 + 0.01
        return abs(x) <= ix and abs(y) <= iy and -0.02 < z < 0.5

    def _sweep(self) -> None:
        """Notice objects that left the workspace (fell out of the bin): they are removed."""
        for body in list(self.objects):
            (x, y, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            held = body in self._held()
            if not held and not self._in_bin(body) and (z < bodies.BIN_WALL_H + 0.05 or z < -0.5):
                self._leave_workspace(body)

    def _leave_workspace(self, body: int) -> None:
        """Remove an object from the scene and list it in truth's `left_workspace`."""
        self._left_workspace.append(self.objects[body].name)
        p.removeBody(body, physicsClientId=self.client)
        del self.objects[body]

    def objects_left(self) -> int:
        return sum(1 for b in self.objects if self._in_bin(b) and b not in self._held())

    # ------------------------------------------------------------ camera
    def capture(self) -> Observation:
        rgb, depth = self.renderer.overhead(self.camera)
        self._frame += 1
        return Observation(rgb, depth, self.camera, self.bin_region(), self._frame, self._open_span_px())

    def _open_span_px(self) -> float | None:
        """The open fingers' outer extent along the closing direction, in pixels at the bin floor."""
        if self.gripper is None:
            return None
        clearance = max(WALL_CLEARANCE_M, WALL_CLEARANCE_SIGMAS * self.wcfg.execution_error_m)
        span_m = self.gripper.profile.stroke_m + 2 * (self.gripper.geom.thickness + clearance)
        return self.camera.metres_to_pixels(span_m, self.camera.pose[2, 3])

    def bin_region(self) -> tuple[int, int, int, int]:
        """The pixels of the pick bin's floor, less FLOOR_EDGE_M at each side: the edge pixels mix
        the floor with the walls' shaded faces, and a 1-px line of wall joined any object near the
        left wall into one blob for the heuristic (its grasp then went to the blob's centre)."""
        ix, iy = bodies.BIN_INNER[0] / 2 - FLOOR_EDGE_M, bodies.BIN_INNER[1] / 2 - FLOOR_EDGE_M
        us, vs = [], []
        for sx in (-1, 1):
            for sy in (-1, 1):
                u, v, _ = self.camera.table_to_pixel(sx * ix, sy * iy, 0.0)
                us.append(u)
                vs.append(v)
        k = self.camera.intrinsics
        return (max(0, int(math.ceil(min(us)))), max(0, int(math.ceil(min(vs)))),
                min(k.width, int(max(us))), min(k.height, int(max(vs))))

    def verify_frame(self) -> np.ndarray:
        """What hangs below the fingertips, scanned from under the home pose looking up (the
        home-pose view of the paper's cell). The tool is at home whenever this is called."""
        return self.renderer.upward(self._home_tip(), self._yaw, self.wcfg.verify_px, self.wcfg.verify_view_m, 0.25)

    # ------------------------------------------------------------ motions
    def approach(self, target: ToolTarget) -> Motion:
        w, g = self.wcfg, self.gripper
        error = (self._exec_rng.gauss(0, w.execution_error_m), self._exec_rng.gauss(0, w.execution_error_m),
                 self._exec_rng.gauss(0, w.execution_error_rad), self._exec_rng.gauss(0, w.depth_error_m))
        if target.at_height:   # a fixed pick height: no camera depth in it, and the arm's own z is exact
            error = error[:3] + (0.0,)
        target = ToolTarget(target.x_m + error[0], target.y_m + error[1], target.z_m + error[3],
                            (target.yaw_rad + error[2]) % math.pi, target.at_height)
        below = 0.0 if target.at_height else w.insertion_m
        tip_z = max(target.z_m - below, w.floor_clearance_m)
        above = (target.x_m, target.y_m, max(tip_z + 0.10, bodies.BIN_WALL_H + 0.10))
        t = self._free_move(above)
        self._truth = {}
        self._carried = []
        self._error = [round(e, 5) for e in error]
        # free space down to just above the highest thing under the open fingers
        start_z = max(tip_z, min(above[2], self._highest_under(target) + START_ABOVE_M))
        self.gripper.reset()
        self._freeze_far_from(target)
        self._teleport((above[0], above[1], start_z), target.yaw_rad)
        t += move_time(above, self._tool_pos, w.descent_speed_m_s, w.tool_accel_m_s2)
        dz = w.descent_speed_m_s * w.time_step_s
        z, peak = start_z, 0.0
        while True:
            z = max(tip_z, z - dz)
            self._drive((target.x_m, target.y_m, z))
            self.step(1)
            t += w.time_step_s
            force = self._tool_force()
            peak = max(peak, force)
            if force > w.collision_force_n:
                self._truth = {"collision_force_n": round(force, 2), "tip_z_m": round(z, 4),
                               "execution_error": self._error}
                return Motion(t, collided=True, peak_force_n=peak)
            if z <= tip_z:
                break
        for _ in range(6):   # the constraint-driven base trails its target by a few steps
            self.step(1)
            t += w.time_step_s
            peak = max(peak, self._tool_force())
        return Motion(t, collided=False, peak_force_n=peak)

    def _freeze_far_from(self, target: ToolTarget) -> None:
        """Make the objects out of the fingers' reach static for this attempt: bodies whose bounding
        box stays FREEZE_MARGIN_M clear of the disc the open fingers sweep cannot be moved by them,
        and the solver then skips them (a resting pile costs most of a step). `_thaw` undoes it
        before anything settles."""
        c = self.client
        reach = self.gripper.profile.stroke_m / 2 + self.gripper.geom.thickness + FREEZE_MARGIN_M
        for body in self.objects:
            if not self._in_bin(body):   # e.g. a toy wedged in the open fingers at home: it must fall
                continue
            (x0, y0, _), (x1, y1, _) = p.getAABB(body, physicsClientId=c)
            dx = max(x0 - target.x_m, 0.0, target.x_m - x1)
            dy = max(y0 - target.y_m, 0.0, target.y_m - y1)
            if math.hypot(dx, dy) > reach:
                info = p.getDynamicsInfo(body, -1, physicsClientId=c)
                self._frozen[body] = (info[0], info[2])
                p.changeDynamics(body, -1, mass=0.0, physicsClientId=c)
                p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)

    def _thaw(self) -> None:
        for body, (mass, inertia) in self._frozen.items():
            if body in self.objects:
                p.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia, physicsClientId=self.client)
        self._frozen.clear()

    def _highest_under(self, target: ToolTarget) -> float:
        """Top of what lies under the open fingers' footprint (ray tests: free space needs no physics)."""
        g = self.gripper
        half = g.profile.stroke_m / 2 + g.geom.thickness
        across = g.profile.finger_width_m / 2 + 0.005
        c, s = math.cos(target.yaw_rad), math.sin(target.yaw_rad)
        starts, ends = [], []
        for a in np.linspace(-half, half, 9):
            for b in (-across, 0.0, across):
                x, y = target.x_m + a * c - b * s, target.y_m + a * s + b * c
                starts.append((x, y, 0.6))
                ends.append((x, y, -0.01))
        hits = p.rayTestBatch(starts, ends, physicsClientId=self.client)
        return max((h[3][2] for h in hits if h[0] >= 0 and h[0] != g.body), default=0.0)

    def _tool_force(self) -> float:
        """Upward force of contacts on the tool (what the arm's force sensor feels during descent)."""
        pts = p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client)
        return sum(pt[9] * pt[7][2] for pt in pts)

    def lift(self) -> Motion:
        """Stepped lift and hold, then the closed-form move home: the tool is set at home carrying
        what rose with it (`_lifted`)."""
        w = self.wcfg
        x, y, z0 = self._tool_pos
        grasped = self._touching_objects()
        before = {b: self._z(b) for b in self.objects}
        profile = trapezoid(w.lift_m, w.tool_speed_m_s, w.tool_accel_m_s2, w.time_step_s)
        # the first stepped_lift_m (the acceleration and the pull out of the pile) is stepped, then
        # the hold; the rest of the lift is free space, timed and done with the move home
        stepped = [dz for dz in profile if dz <= w.stepped_lift_m] or profile[:1]
        for dz in stepped:
            self._drive((x, y, z0 + dz))
            self.step(1)
        hold = int(round(w.hold_s / w.time_step_s))
        self.step(hold)
        t = (len(profile) + hold) * w.time_step_s
        home = self._home_tip()
        t += self._free_move(home)
        carried = self._lifted(before, 0.5 * stepped[-1])
        self._carry(carried, home)
        self._carried = carried
        self._truth = {"held": [self.objects[b].name for b in carried], "holding": bool(carried),
                       "touched_at_close": [self.objects[b].name for b in grasped],
                       "execution_error": getattr(self, "_error", None)}
        return Motion(t)

    def _z(self, body: int) -> float:
        return p.getBasePositionAndOrientation(body, physicsClientId=self.client)[0][2]

    def _lifted(self, before: dict[int, float], rise_m: float) -> list[int]:
        """What the lift carried: bodies that rose by `rise_m` or more and touch the gripper or
        another such body. A body rubbing against a neighbour while it hangs in the fingers is
        carried (`_held` would not count it until it hangs free)."""
        g = self.gripper.body
        risen = {b for b, z in before.items() if b in self.objects and self._z(b) - z >= rise_m}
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
        shift = np.subtract(tip, self._tool_pos)
        for b in carried:
            pos, orn = p.getBasePositionAndOrientation(b, physicsClientId=c)
            p.resetBasePositionAndOrientation(b, np.add(pos, shift).tolist(), orn, physicsClientId=c)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        pos, orn = p.getBasePositionAndOrientation(self.gripper.body, physicsClientId=c)
        p.resetBasePositionAndOrientation(self.gripper.body, np.add(pos, shift).tolist(), orn, physicsClientId=c)
        p.resetBaseVelocity(self.gripper.body, [0, 0, 0], [0, 0, 0], physicsClientId=c)
        self._drive(tuple(tip))

    def _held(self) -> list[int]:
        """Objects supported by the gripper alone: touching it, and touching nothing but it and each
        other (physics, read for the transport and as ground truth; the label never sees it)."""
        if self.gripper is None or self.gripper.body is None:
            return []
        c, g = self.client, self.gripper.body
        touching = {pt[2] for pt in p.getContactPoints(bodyA=g, physicsClientId=c)} & set(self.objects)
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

    def release_held(self) -> None:
        """Open the fingers where the tool is and let what falls come to rest."""
        self._thaw()
        if self.gripper is None:
            return
        held = self._held()
        self.gripper.open_jaws()
        if held or self._touching():
            self.step(int(0.15 / self.wcfg.time_step_s))
        self.gripper.reset()
        self._settle(0.6, still_m_s=0.03)   # as after a put-back: at a few cm/s the next frame is as good
        for body in self._touching_objects():
            if not self._in_bin(body):
                # wedged between the fully open fingers (a toy longer than the stroke): a cell's
                # operator takes it off; it counts as having left the workspace
                self._leave_workspace(body)
        self._sweep()

    def _touching_objects(self) -> list[int]:
        pts = p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client)
        return sorted({pt[2] for pt in pts} & set(self.objects))

    def _touching(self) -> bool:
        return bool(p.getContactPoints(bodyA=self.gripper.body, physicsClientId=self.client))

    def place(self, mode: str) -> Motion:
        self._thaw()
        w = self.wcfg
        # what the lift carried home, whether or not its contacts are up to date after the carry
        held = sorted(set(self._held()) | {b for b in self._carried if b in self.objects and not self._in_bin(b)})
        home = self._home_tip()
        if mode == "bin":
            dest = (bodies.PLACE_BIN_XY[0], bodies.PLACE_BIN_XY[1], 0.3)
            for b in held:   # dropped into the place bin: out of this scene
                p.removeBody(b, physicsClientId=self.client)
                del self.objects[b]
        elif mode == "back":
            ix, iy = bodies.BIN_INNER[0] / 2 - 0.07, bodies.BIN_INNER[1] / 2 - 0.07
            dest = (self._rng.uniform(-ix, ix), self._rng.uniform(-iy, iy), 0.3)
            z = None
            for b in held:
                orn = p.getQuaternionFromEuler([0, 0, self._rng.uniform(0, 2 * math.pi)])
                z = self._drop_height(self.objects[b], dest, z)
                p.resetBasePositionAndOrientation(b, (dest[0], dest[1], z), orn, physicsClientId=self.client)
                p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        else:
            raise AdapterError(f"place mode '{mode}'; allowed: bin, back")
        t = move_time(home, dest, w.tool_speed_m_s, w.tool_accel_m_s2) * 2 + 0.5
        self.gripper.reset()
        self._teleport(home, 0.0)
        if mode == "back" and held:
            # a toy put back can roll on for a second; at a few cm/s the next frame is as good
            self._settle(0.6, still_m_s=0.03)
        self._sweep()
        return Motion(t)

    def _drop_height(self, spec: ObjectSpec, dest, above: float | None) -> float:
        """Where an object put back at `dest` is let go: its bottom 2 cm above what lies under its
        footprint (or above the previous object let go there), so it settles in a few steps."""
        half = spec.half_extents()   # zeros for mesh and URDF files: 5 cm is assumed
        r, size = max(half[:2]) or 0.05, max(half) or 0.05
        if above is None:
            starts = [(dest[0] + a, dest[1] + b, 0.6) for a in (-r, 0.0, r) for b in (-r, 0.0, r)]
            hits = p.rayTestBatch(starts, [(x, y, -0.01) for x, y, _ in starts], physicsClientId=self.client)
            floor = max((h[3][2] for h in hits if h[0] >= 0), default=0.0)
        else:
            floor = above + 2 * size
        lift = bodies.bottom_height(spec) if spec.parts else size
        return floor + lift + 0.02

    def home(self) -> Motion:
        self._thaw()
        home = self._home_tip()
        t = self._free_move(home)
        if self._touching():
            self.release_held()
        self.gripper.reset()
        self._teleport(home, 0.0)
        return Motion(t)

    def truth(self) -> dict[str, Any]:
        out = dict(self._truth)
        out.setdefault("holding", False)
        out["objects_left"] = self.objects_left()
        out["left_workspace"] = list(self._left_workspace)
        return out

    def set_members(self, objects: str) -> list[str]:
        return set_members(objects)

    # ------------------------------------------------------------ for tests and tools
    def object_names(self) -> list[str]:
        return [self.objects[b].name for b in sorted(self.objects)]

    def poses(self) -> list[tuple[float, ...]]:
        return [tuple(round(v, 6) for v in p.getBasePositionAndOrientation(b, physicsClientId=self.client)[0])
                for b in sorted(self.objects)]

    def place_object(self, spec: ObjectSpec, xy=(0.0, 0.0), yaw: float = 0.0) -> int:
        """Put one object at rest in the bin (single-object tests)."""
        z = bodies.bottom_height(spec) + 0.002
        body = self.factory.create(spec, (xy[0], xy[1], z), bodies.yaw_quaternion(yaw))
        self.objects[body] = spec
        self._settle(1.0)
        return body


def make_world(cfg) -> PybulletWorld:
    return PybulletWorld(cfg)
