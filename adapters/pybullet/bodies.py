"""Building pybullet bodies: the static cell (table, white pick bin, blue place bin) and objects.

Collision and visual shapes are made once per spec and client and reused, so a new scene only
creates multibodies. Compound bodies get their mass, centre of mass and inertia set explicitly:
`createMultiBody` would otherwise give them the bounding box's inertia about the frame origin.
"""

from __future__ import annotations

import math

import pybullet as p

from adapters.pybullet.objects import ObjectSpec, Part

# The bins' walls (their floor sizes and wall height are [world] settings: bin_x_m, bin_y_m, bin_wall_m).
BIN_WALL_T = 0.012
PLACE_BIN_INNER = (0.60, 0.40)   # the blue place bin, beside the pick bin
PLACE_BIN_GAP_M = 0.05           # at least this between the two bins' walls ...
PLACE_BIN_MIN_Y_M = 0.62         # ... and its centre at least this far along +y: out of the camera's view at 1 m
# Rolling (and spinning) friction arm of the softest object, metres: about half the contact patch a
# plush toy flattens into under its own weight; scaled by softness (rigid objects keep 0.5 mm).
SOFT_ROLLING_M = 0.01


def place_bin_centre(pick_inner: tuple[float, float]) -> tuple[float, float]:
    """The place bin beside the pick bin along +y (out of the overhead camera's view at 1 m)."""
    beside = pick_inner[1] / 2 + 2 * BIN_WALL_T + PLACE_BIN_GAP_M + PLACE_BIN_INNER[1] / 2
    return (0.0, max(PLACE_BIN_MIN_Y_M, beside))


def build_bin(client: int, centre: tuple[float, float], inner: tuple[float, float], wall_h: float,
              color, friction: float) -> int:
    """A bin from boxes (the tray URDF's grey texture cannot be replaced under EGL)."""
    ix, iy = inner[0] / 2, inner[1] / 2
    t, h = BIN_WALL_T, wall_h
    boxes = [  # (half extents, centre)
        ((ix + t, iy + t, 0.005), (0, 0, -0.005)),
        ((t / 2, iy + t, h / 2), (ix + t / 2, 0, h / 2)),
        ((t / 2, iy + t, h / 2), (-ix - t / 2, 0, h / 2)),
        ((ix, t / 2, h / 2), (0, iy + t / 2, h / 2)),
        ((ix, t / 2, h / 2), (0, -iy - t / 2, h / 2)),
    ]
    col = p.createCollisionShapeArray([p.GEOM_BOX] * 5, halfExtents=[b[0] for b in boxes],
                                      collisionFramePositions=[b[1] for b in boxes], physicsClientId=client)
    vis = p.createVisualShapeArray([p.GEOM_BOX] * 5, halfExtents=[b[0] for b in boxes],
                                   visualFramePositions=[b[1] for b in boxes],
                                   rgbaColors=[[*color, 1]] * 5, physicsClientId=client)
    body = p.createMultiBody(0, col, vis, basePosition=[centre[0], centre[1], 0], physicsClientId=client)
    p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
    return body


def build_table(client: int) -> int:
    """The table under both bins only: the home pose is beside it, so the verify camera under the
    home pose sees nothing but the tool (TinyRenderer also misbehaves on large faces behind it)."""
    half = (0.40, 0.55, 0.01)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.35, 0.33, 0.30, 1], physicsClientId=client)
    return p.createMultiBody(0, col, vis, basePosition=[0, 0.30, -0.021], physicsClientId=client)


def _geom(part: Part) -> dict:
    if part.shape == "sphere":
        return {"shapeType": p.GEOM_SPHERE, "radius": part.dims[0]}
    if part.shape == "box":
        return {"shapeType": p.GEOM_BOX, "halfExtents": [d / 2 for d in part.dims]}
    return {"shapeType": p.GEOM_CYLINDER, "radius": part.dims[0], "length": part.dims[1]}


def _inertia(spec: ObjectSpec) -> tuple[list[float], list[float]]:
    """Centre of mass and principal-axis-aligned inertia diagonal of uniform-density parts."""
    vols = [pt.volume for pt in spec.parts]
    total = sum(vols)
    com = [sum(v * pt.pos[i] for v, pt in zip(vols, spec.parts)) / total for i in range(3)]
    diag = [0.0, 0.0, 0.0]
    for v, pt in zip(vols, spec.parts):
        m = spec.mass * v / total
        if pt.shape == "sphere":
            own = [0.4 * m * pt.dims[0] ** 2] * 3
        elif pt.shape == "box":
            x, y, z = pt.dims
            own = [m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12]
        else:
            r, h = pt.dims
            own = [m * (3 * r * r + h * h) / 12] * 2 + [0.5 * m * r * r]
        d = [pt.pos[i] - com[i] for i in range(3)]
        # parallel axis theorem, diagonal terms only (the off-diagonal ones are small for these shapes)
        diag = [diag[0] + own[0] + m * (d[1] ** 2 + d[2] ** 2), diag[1] + own[1] + m * (d[0] ** 2 + d[2] ** 2),
                diag[2] + own[2] + m * (d[0] ** 2 + d[1] ** 2)]
    return com, diag


class BodyFactory:
    """Makes object bodies on one client; caches shapes per spec."""

    def __init__(self, client: int, default_friction: float):
        self.client = client
        self.default_friction = default_friction
        self._shapes: dict[str, tuple[int, int, list[float], list[float]]] = {}

    def _shapes_for(self, spec: ObjectSpec):
        key = f"{spec.set_name}/{spec.name}"
        if key not in self._shapes:
            com, diag = _inertia(spec)
            geoms = [_geom(pt) for pt in spec.parts]
            # frames relative to the centre of mass, which is the body frame's origin here
            frames = [[pt.pos[i] - com[i] for i in range(3)] for pt in spec.parts]
            kw = dict(shapeTypes=[g["shapeType"] for g in geoms],
                      radii=[g.get("radius", 0.01) for g in geoms],
                      halfExtents=[g.get("halfExtents", [0.01] * 3) for g in geoms],
                      lengths=[g.get("length", 0.01) for g in geoms])
            col = p.createCollisionShapeArray(collisionFramePositions=frames, physicsClientId=self.client, **kw)
            vis = p.createVisualShapeArray(visualFramePositions=frames, rgbaColors=[[*spec.color, 1]] * len(geoms),
                                           physicsClientId=self.client, **kw)
            self._shapes[key] = (col, vis, com, diag)
        return self._shapes[key]

    def create(self, spec: ObjectSpec, pos, orn) -> int:
        c = self.client
        if spec.file.endswith(".urdf"):
            body = p.loadURDF(spec.file, pos, orn, globalScaling=spec.scale, physicsClientId=c)
            if spec.mass > 0:
                p.changeDynamics(body, -1, mass=spec.mass, physicsClientId=c)
        elif spec.file:
            key = f"{spec.set_name}/{spec.name}"
            if key not in self._shapes:
                col = p.createCollisionShape(p.GEOM_MESH, fileName=spec.file, meshScale=[spec.scale] * 3, physicsClientId=c)
                vis = p.createVisualShape(p.GEOM_MESH, fileName=spec.file, meshScale=[spec.scale] * 3,
                                          rgbaColor=[*spec.color, 1], physicsClientId=c)
                self._shapes[key] = (col, vis, [0, 0, 0], [])
            col, vis, _, _ = self._shapes[key]
            body = p.createMultiBody(spec.mass, col, vis, pos, orn, physicsClientId=c)
        else:
            col, vis, _, diag = self._shapes_for(spec)
            body = p.createMultiBody(spec.mass, col, vis, pos, orn, physicsClientId=c)
            p.changeDynamics(body, -1, localInertiaDiagonal=diag, physicsClientId=c)
        self._dynamics(body, spec)
        return body

    def _dynamics(self, body: int, spec: ObjectSpec) -> None:
        c = self.client
        friction = spec.friction if spec.friction is not None else self.default_friction
        contact = spec.contact()
        for link in range(-1, p.getNumJoints(body, physicsClientId=c)):
            kw = dict(lateralFriction=friction, rollingFriction=0.0005, spinningFriction=0.001,
                      frictionAnchor=1, linearDamping=0.05, angularDamping=0.1)
            if contact is not None:
                kw.update(contactStiffness=contact[0], contactDamping=contact[1])
                # a soft body flattens where it rests: the patch resists rolling and spinning (a
                # plush ball stops where it lands; rigid spheres of the same shape rolled on for
                # a second after every put-back)
                arm = SOFT_ROLLING_M * spec.softness
                kw.update(rollingFriction=arm, spinningFriction=arm)
            p.changeDynamics(body, link, physicsClientId=c, **kw)


def bottom_height(spec: ObjectSpec) -> float:
    """Height of the centre of mass above the resting bottom (0 for files: they settle on drop)."""
    if not spec.parts:
        return 0.0
    com, _ = _inertia(spec)
    return com[2]


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
