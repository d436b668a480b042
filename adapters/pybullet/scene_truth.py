"""Ground truth of the pile as the overhead camera sees it: each object's visible footprint from a
segmentation render (perfect perception), its top, and how much of it lies under others.

Only an upper-bound policy (policies/truth.py) reads this; a real cell has nothing like it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pybullet as p

from adapters.core.camera import CameraModel
from adapters.core.values import ObjectTruth
from adapters.pybullet.objects import ObjectSpec

MIN_PIXELS = 4   # fewer visible pixels than this: the object is hidden, not listed


def projected_area_m2(half_extents: tuple[float, float, float], quaternion, aabb) -> float:
    """Top-down shadow of the object's oriented bounding box (exact for a box, an upper bound for
    rounder shapes); the axis-aligned box's footprint when the extents are unknown (user meshes)."""
    hx, hy, hz = half_extents
    if hx <= 0 or hy <= 0 or hz <= 0:
        (x0, y0, _), (x1, y1, _) = aabb
        return max((x1 - x0) * (y1 - y0), 1e-9)
    r = np.asarray(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    nz = np.abs(r[2])  # |z . axis| for the box's x, y, z axes
    return 4.0 * (hy * hz * nz[0] + hx * hz * nz[1] + hx * hy * nz[2])


def _short_side(rect) -> tuple[tuple[float, float], float, float, float]:
    """Centre, short and long side (pixels) and the image angle of the short side of a rotated
    rectangle, from its corners (not minAreaRect's angle, whose convention changed across OpenCV)."""
    box = cv2.boxPoints(rect)
    e1, e2 = box[1] - box[0], box[2] - box[1]
    n1, n2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    short, long_, edge = (n1, n2, e1) if n1 <= n2 else (n2, n1, e2)
    return rect[0], short, long_, math.atan2(float(edge[1]), float(edge[0])) % math.pi


def scene_truth(objects: dict[int, ObjectSpec], seg: np.ndarray, camera: CameraModel,
                client: int) -> tuple[ObjectTruth, ...]:
    """One ObjectTruth per object of `objects` (body id -> spec) that shows in `seg` (body ids per pixel)."""
    fx = camera.intrinsics.fx
    cam_z = float(camera.pose[2, 3])
    out = []
    for body, spec in sorted(objects.items()):
        vs, us = np.nonzero(seg == body)
        if len(us) < MIN_PIXELS:
            continue
        aabb = p.getAABB(body, physicsClientId=client)
        top_z = float(aabb[1][2])
        # the silhouette's widest part is somewhere between bottom and top: scale pixels at mid-height
        metres_per_px = (cam_z - (aabb[0][2] + top_z) / 2) / fx
        rect = cv2.minAreaRect(np.stack([us, vs], axis=1).astype(np.float32))
        (cu, cv), short_px, long_px, angle = _short_side(rect)
        _, quat = p.getBasePositionAndOrientation(body, physicsClientId=client)
        full_px = projected_area_m2(spec.half_extents(), quat, aabb) / metres_per_px ** 2
        out.append(ObjectTruth(
            name=spec.name, u=float(cu), v=float(cv), angle=angle % math.pi,
            short_m=float(short_px * metres_per_px), long_m=float(long_px * metres_per_px),
            top_z_m=top_z, visible=float(min(1.0, len(us) / max(full_px, 1.0))), pixels=int(len(us))))
    return tuple(out)
