"""The scene of the simulated cell: the table, the white pick bin and the blue place bin, and the
objects in the pick bin.

A new scene drops a seeded pile into the bin and lets it settle. Objects that fall out of the bin
leave the workspace: they are removed and listed. During an attempt the objects out of the open
fingers' reach can be frozen (made static: the solver skips them) and are thawed before anything
settles again. What the gripper holds is the tool's to say (tool.py): the scene asks for it by a
callable where it must not count or sweep a held object.
"""

from __future__ import annotations

import math
import random
from typing import Callable

import numpy as np
import pybullet as p

from adapters.core.camera import CameraModel
from adapters.pybullet import bodies
from adapters.pybullet.objects import ObjectSpec

FLOOR_EDGE_M = 0.005              # the bin region stops this far inside the walls (bin_region)

Held = Callable[[], list[int]]   # the bodies the gripper holds now


class Scene:
    def __init__(self, wcfg, step: Callable[[int], None]):
        self.wcfg = wcfg
        self.inner = (wcfg.bin_x_m, wcfg.bin_y_m)   # the pick bin's floor, centred under the camera
        self.wall_h = wcfg.bin_wall_m
        self.place_xy = bodies.place_bin_centre(self.inner)
        self._step = step                     # steps the physics (with the mounted gripper's controller)
        self.client: int | None = None
        self.objects: dict[int, ObjectSpec] = {}
        self.left_workspace: list[str] = []
        self._rng = random.Random(0)          # the pile and where objects are put back
        self._frozen: dict[int, tuple[float, tuple]] = {}   # body -> (mass, local inertia) while frozen

    def build(self, client: int) -> None:
        """The static cell: table, pick bin, place bin."""
        self.client = client
        self.pick_bin, self.place_bin = self.build_static(client)
        self.factory = bodies.BodyFactory(client, self.wcfg.object_friction)

    def build_static(self, client: int) -> tuple[int, int]:
        """The table and both bins in `client` (the cell's own, or the empty cell a windowed render
        is placed into: world.py); (pick bin, place bin)."""
        w = self.wcfg
        bodies.build_table(client)
        pick = bodies.build_bin(client, (0.0, 0.0), self.inner, self.wall_h, (0.97, 0.97, 0.97), w.bin_friction)
        place = bodies.build_bin(client, self.place_xy, bodies.PLACE_BIN_INNER, self.wall_h,
                                 (0.15, 0.3, 0.85), w.bin_friction)
        return pick, place

    def bin_outline(self, camera: CameraModel) -> tuple[int, int, int, int]:
        """Pixel bounds (u0, v0, u1, v1, not clipped to the frame) of the whole pick bin, its walls'
        outer faces from the table to their tops."""
        ox, oy = self.inner[0] / 2 + bodies.BIN_WALL_T, self.inner[1] / 2 + bodies.BIN_WALL_T
        us, vs = [], []
        for x in (-ox, ox):
            for y in (-oy, oy):
                for z in (-0.01, self.wall_h):
                    u, v, _ = camera.table_to_pixel(x, y, z)
                    us.append(u)
                    vs.append(v)
        return int(math.floor(min(us))), int(math.floor(min(vs))), int(math.ceil(max(us))) + 1, int(math.ceil(max(vs))) + 1

    # ------------------------------------------------------------ the pile
    def populate(self, seed: int, specs: list[ObjectSpec], num_objects: int) -> None:
        """Clear the bin and drop `num_objects` drawn from `specs` (seeded) into it; let them settle."""
        self.clear_objects()
        self._rng = random.Random(seed)
        rng = self._rng
        pool = list(specs)
        if len(pool) >= num_objects:
            chosen = rng.sample(pool, num_objects)
        else:
            chosen = [rng.choice(pool) for _ in range(num_objects)]
        ix, iy = self._drop_half(0.06)
        z = self.wcfg.drop_height_m
        for spec in chosen:
            pos = (rng.uniform(-ix, ix), rng.uniform(-iy, iy), z)
            orn = p.getQuaternionFromEuler([rng.uniform(0, 2 * math.pi) for _ in range(3)])
            body = self.factory.create(spec, pos, orn)
            self.objects[body] = spec
            z += 2 * max(spec.half_extents()) + 0.01
        self.settle(self.wcfg.settle_s + 0.1 * len(chosen))
        self.left_workspace = []

    def _drop_half(self, wall_margin_m: float) -> tuple[float, float]:
        """Half-sides of where objects are dropped: `[world] drop_x_m` x `drop_y_m` when set, else the
        bin less `wall_margin_m` at each wall."""
        w = self.wcfg
        if w.drop_x_m is not None and w.drop_y_m is not None:
            return w.drop_x_m / 2, w.drop_y_m / 2
        return self.inner[0] / 2 - wall_margin_m, self.inner[1] / 2 - wall_margin_m

    def clear_objects(self) -> None:
        self._frozen.clear()
        for body in list(self.objects):
            p.removeBody(body, physicsClientId=self.client)
        self.objects.clear()

    def place_object(self, spec: ObjectSpec, xy=(0.0, 0.0), yaw: float = 0.0, roll: float = 0.0) -> int:
        """Put one object at rest in the bin (single-object tests): as the catalogue builds it, turned
        by `yaw` about the vertical; with `roll`, first turned that much about its own x axis (pi/2
        lays the cracker box, built standing on its 158 x 60 mm end, on its broad side) and set with
        its lowest point just above the floor."""
        if not roll:
            z = bodies.bottom_height(spec) + 0.002
            body = self.factory.create(spec, (xy[0], xy[1], z), bodies.yaw_quaternion(yaw))
        else:
            orn = p.getQuaternionFromEuler([roll, 0.0, yaw])
            body = self.factory.create(spec, (xy[0], xy[1], 0.5), orn)
            lowest = p.getAABB(body, physicsClientId=self.client)[0][2]
            p.resetBasePositionAndOrientation(body, (xy[0], xy[1], 0.5 - lowest + 0.002), orn,
                                              physicsClientId=self.client)
        self.objects[body] = spec
        self.settle(1.0)
        return body

    def settle(self, max_s: float, still_m_s: float = 0.01) -> float:
        """Step until every object moves slower than `still_m_s` (or `max_s`); returns the simulated time."""
        dt, t = self.wcfg.time_step_s, 0.0
        while t < max_s:
            self._step(12)
            t += 12 * dt
            if all(np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client)[0]) < still_m_s
                   for b in self.objects):
                break
        return t

    def z(self, body: int) -> float:
        return p.getBasePositionAndOrientation(body, physicsClientId=self.client)[0][2]

    # ------------------------------------------------------------ in the bin or not
    def in_bin(self, body: int) -> bool:
        (x, y, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        ix, iy = self.inner[0] / 2 + 0.01, self.inner[1] / 2 + 0.01
        return abs(x) <= ix and abs(y) <= iy and -0.02 < z < 0.5

    def sweep(self, held: Held) -> None:
        """Notice objects that left the workspace (fell out of the bin): they are removed."""
        for body in list(self.objects):
            (x, y, z), _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            is_held = body in held()
            if not is_held and not self.in_bin(body) and (z < self.wall_h + 0.05 or z < -0.5):
                self.leave_workspace(body)

    def leave_workspace(self, body: int) -> None:
        """Remove an object from the scene and list it in `left_workspace`."""
        self.left_workspace.append(self.objects[body].name)
        p.removeBody(body, physicsClientId=self.client)
        del self.objects[body]

    def objects_left(self, held: Held) -> int:
        return sum(1 for b in self.objects if self.in_bin(b) and b not in held())

    # ------------------------------------------------------------ during an attempt
    def freeze_far_from(self, x_m: float, y_m: float, reach_m: float) -> None:
        """Make the objects farther than `reach_m` from (x, y) static for this attempt: bodies whose
        bounding box stays that clear of the disc the open fingers sweep cannot be moved by them,
        and the solver then skips them (a resting pile costs most of a step). `thaw` undoes it
        before anything settles."""
        self.freeze_far_from_segment((x_m, y_m), (x_m, y_m), reach_m)

    def freeze_far_from_segment(self, a: tuple[float, float], b: tuple[float, float], reach_m: float) -> None:
        """As `freeze_far_from` for a tool that travels from `a` to `b` on the table (a push): the
        objects whose bounding box stays `reach_m` clear of every point of the segment are made static."""
        c = self.client
        for body in self.objects:
            if not self.in_bin(body) or body in self._frozen:   # e.g. a toy wedged in the open fingers at home: it must fall
                continue
            (x0, y0, _), (x1, y1, _) = p.getAABB(body, physicsClientId=c)
            if _segment_to_box(a, b, (x0, y0, x1, y1)) > reach_m:
                info = p.getDynamicsInfo(body, -1, physicsClientId=c)
                self._frozen[body] = (info[0], info[2])
                p.changeDynamics(body, -1, mass=0.0, physicsClientId=c)
                p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=c)

    def largest_extent(self) -> float:
        """The longest horizontal diagonal of an object's bounding box in the bin, metres (0 when empty):
        how far beyond the tool an object it pushes can reach a neighbour."""
        out = 0.0
        for body in self.objects:
            (x0, y0, _), (x1, y1, _) = p.getAABB(body, physicsClientId=self.client)
            out = max(out, math.hypot(x1 - x0, y1 - y0))
        return out

    def planar(self) -> dict[int, tuple[float, float]]:
        """Every object's (x, y) on the table now."""
        return {b: tuple(p.getBasePositionAndOrientation(b, physicsClientId=self.client)[0][:2]) for b in self.objects}

    def thaw(self) -> None:
        for body, (mass, inertia) in self._frozen.items():
            if body in self.objects:
                p.changeDynamics(body, -1, mass=mass, localInertiaDiagonal=inertia, physicsClientId=self.client)
        self._frozen.clear()

    def drop_in_place_bin(self, held: list[int]) -> tuple[float, float, float]:
        """What is dropped into the place bin leaves this scene; returns where the tool lets go."""
        dest = (self.place_xy[0], self.place_xy[1], 0.3)
        for b in held:
            p.removeBody(b, physicsClientId=self.client)
            del self.objects[b]
        return dest

    def put_back(self, held: list[int]) -> tuple[float, float, float]:
        """Set what is held down at a random spot in the pick bin, at a random yaw, stacked if more
        than one; returns where the tool lets go. The caller lets it settle."""
        ix, iy = self._drop_half(0.07)
        dest = (self._rng.uniform(-ix, ix), self._rng.uniform(-iy, iy), 0.3)
        z = None
        for b in held:
            orn = p.getQuaternionFromEuler([0, 0, self._rng.uniform(0, 2 * math.pi)])
            z = self._drop_height(self.objects[b], dest, z)
            p.resetBasePositionAndOrientation(b, (dest[0], dest[1], z), orn, physicsClientId=self.client)
            p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        return dest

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

    # ------------------------------------------------------------ seen from the camera
    def bin_region(self, camera: CameraModel) -> tuple[int, int, int, int]:
        """The pixels of the pick bin's floor, less FLOOR_EDGE_M at each side: the edge pixels mix
        the floor with the walls' shaded faces, and a 1-px line of wall joined any object near the
        left wall into one blob for the heuristic (its grasp then went to the blob's centre)."""
        ix, iy = self.inner[0] / 2 - FLOOR_EDGE_M, self.inner[1] / 2 - FLOOR_EDGE_M
        us, vs = [], []
        for sx in (-1, 1):
            for sy in (-1, 1):
                u, v, _ = camera.table_to_pixel(sx * ix, sy * iy, 0.0)
                us.append(u)
                vs.append(v)
        k = camera.intrinsics
        return (max(0, int(math.ceil(min(us)))), max(0, int(math.ceil(min(vs)))),
                min(k.width, int(max(us))), min(k.height, int(max(vs))))

    # ------------------------------------------------------------ for tests and tools
    def object_names(self) -> list[str]:
        return [self.objects[b].name for b in sorted(self.objects)]

    def poses(self) -> list[tuple[float, ...]]:
        return [tuple(round(v, 6) for v in p.getBasePositionAndOrientation(b, physicsClientId=self.client)[0])
                for b in sorted(self.objects)]


def _segment_to_box(a, b, box) -> float:
    """Least planar distance from the segment a-b to the axis-aligned box (x0, y0, x1, y1): sampled
    along the segment every 5 mm (the box distance of a point is exact; a few mm is far below the
    margins it is compared with)."""
    x0, y0, x1, y1 = box
    n = max(1, int(math.ceil(math.dist(a, b) / 0.005)))
    best = math.inf
    for i in range(n + 1):
        f = i / n
        x, y = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
        best = min(best, math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1)))
    return best
