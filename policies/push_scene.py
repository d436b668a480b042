"""What a push rule sees in a frame: the bin region's height map, the objects standing on its floor,
and whether a top-down grasp can take each of them now.

Everything is in frame pixels, measured at the bin floor's depth (`Scene.px_per_m`): the camera
looks straight down, so one scale serves the whole floor. Holes (depth 0, a D435's shadow bands and
dark or shiny surfaces) are NaN here: neither an object nor free floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from adapters.core.values import Observation
from policies.base import floor_depth, open_fingers_inside

#: closing directions tried when asking whether an object can be grasped (every 11.25 degrees)
GRASP_ANGLES = 16
#: depth samples across each finger's landing zone (along, across), as the `truth` policy samples
ZONE_SAMPLES = (5, 7)


@dataclass(frozen=True)
class Fingers:
    """The mounted fingers, in metres: what decides whether a grasp fits and where a push may go."""

    stroke_m: float          # largest opening between the jaws
    width_m: float           # extent of the finger pads across the closing direction
    thickness_m: float       # a finger's extent along the closing direction
    closed_m: float          # the gap left between the jaws when closed on nothing
    span_px: float | None    # the open fingers' outer extent with the wall clearance (Observation.open_span_px)

    def tip_half_m(self) -> tuple[float, float]:
        """Half the closed fingertips' footprint (along the travel, across it): the jaws close across
        the push (the simulated tool's `push_jaw_yaw`), so the pads' width lies along the travel and
        the closed block (two thicknesses and the gap left when closed) across it."""
        return self.width_m / 2, (2 * self.thickness_m + self.closed_m) / 2


@dataclass
class Blob:
    """One object standing on the floor: its pixels (frame u, v) and what a grasp needs of it."""

    label: int
    us: np.ndarray
    vs: np.ndarray
    top_m: float             # its highest point above the floor
    name: str | None = None

    @property
    def centre(self) -> np.ndarray:
        return np.array([float(self.us.mean()), float(self.vs.mean())])

    def extents(self, angle: float) -> tuple[float, float]:
        """(behind, ahead): how far its pixels reach from its centre against and along `angle`, px."""
        c = self.centre
        t = (self.us - c[0]) * math.cos(angle) + (self.vs - c[1]) * math.sin(angle)
        return float(-t.min()), float(t.max())

    def short_side_px(self) -> float:
        """The short side of its minimum-area rectangle (what closing across its narrowest side needs)."""
        pts = np.stack([self.us, self.vs], axis=1).astype(np.float32)
        (_, _), (w, h), _ = cv2.minAreaRect(pts)
        return float(min(w, h)) + 1.0   # pixel centres: a blob n px across spans n px of table


@dataclass
class Scene:
    """The bin region's heights above the floor and the objects on it."""

    region: tuple[int, int, int, int]
    heights: np.ndarray      # frame-sized, metres above the floor; NaN: a hole or outside the region
    labels: np.ndarray       # frame-sized, blob label per pixel, 0: none
    blobs: list[Blob]
    px_per_m: float

    def px(self, metres: float) -> float:
        return metres * self.px_per_m


def height_map(observation: Observation, depth: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Heights above the bin floor inside the bin region (NaN elsewhere and in holes), and the
    pixels per metre at the floor; None when the region has no depth at all."""
    u0, v0, u1, v1 = observation.search_region
    crop = depth[v0:v1, u0:u1].astype(np.float64)
    floor = floor_depth(crop)
    if floor is None:
        return None
    heights = np.full(depth.shape, np.nan)
    valid = np.isfinite(crop) & (crop > 0)
    heights[v0:v1, u0:u1] = np.where(valid, floor - crop, np.nan)
    return heights, observation.camera.metres_to_pixels(1.0, floor)


def segment(observation: Observation, min_height_m: float, min_area_m2: float) -> Scene | None:
    """The objects on the floor from the depth image alone: connected components of what stands more
    than `min_height_m` above it, after an opening that drops single noisy pixels and a closing that
    bridges the hole bands inside an object; components smaller than `min_area_m2` are noise."""
    if observation.depth is None:
        return None
    # a 5 x 5 median first: a D435's per-pixel noise (the simulated one's reaches +-8 mm at 1 m) would
    # otherwise put the floor's own pixels above `min_height_m`; it keeps edges and lets a hole stay
    # a hole only where holes are the majority around it
    depth = cv2.medianBlur(np.ascontiguousarray(observation.depth, dtype=np.float32), 5)
    found = height_map(observation, depth)
    if found is None:
        return None
    heights, px_per_m = found
    standing = np.nan_to_num(heights, nan=0.0) > min_height_m
    mask = standing.astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel) & np.isfinite(heights)
    count, labels = cv2.connectedComponents(mask, connectivity=8)
    min_px = min_area_m2 * px_per_m ** 2
    blobs, kept = [], np.zeros_like(labels)
    for label in range(1, count):
        vs, us = np.nonzero(labels == label)
        if us.size < min_px:
            continue
        kept[vs, us] = len(blobs) + 1
        blobs.append(Blob(len(blobs) + 1, us, vs, float(np.nanmax(heights[vs, us]))))
    return Scene(observation.search_region, heights, kept, blobs, px_per_m)


def fingers_of(observation: Observation, thickness_m: float, default_stroke_m: float) -> Fingers:
    g = observation.gripper
    if g is None:
        return Fingers(default_stroke_m, 0.02, thickness_m, 0.004, observation.open_span_px)
    return Fingers(g.stroke_m, g.finger_width_m, thickness_m, g.min_width_m, observation.open_span_px)


@dataclass(frozen=True)
class GraspTest:
    """Whether a top-down grasp can take an object: it fits between the open fingers across some
    direction (`margin_m` to spare), the open span lands inside the bin region, and neither finger's
    landing zone holds anything higher than where the fingertips go (`insertion_m` below its top)."""

    margin_m: float
    insertion_m: float

    def fitting_angles(self, blob: Blob, scene: Scene, fingers: Fingers) -> list[float]:
        out = []
        for k in range(GRASP_ANGLES):
            angle = k * math.pi / GRASP_ANGLES
            behind, ahead = blob.extents(angle)
            if (behind + ahead + 1.0) / scene.px_per_m + 2 * self.margin_m <= fingers.stroke_m:
                out.append(angle)
        return out

    def graspable_at(self, blob: Blob, centre: np.ndarray, scene: Scene, fingers: Fingers,
                     angles: list[float], others: np.ndarray) -> bool:
        """Whether some fitting angle takes `blob` with its centre at `centre` (where a push may
        leave it); `others` is the height map without the blob's own pixels."""
        span = fingers.span_px if fingers.span_px is not None else scene.px(fingers.stroke_m + 2 * fingers.thickness_m)
        tips = max(blob.top_m - self.insertion_m, 0.0)
        for angle in angles:
            if not open_fingers_inside(centre[0], centre[1], angle, span, scene.region):
                continue
            if self._zones_clear(centre, angle, scene, fingers, others, tips):
                return True
        return False

    @staticmethod
    def _zones_clear(centre, angle, scene: Scene, fingers: Fingers, others: np.ndarray, tips_m: float) -> bool:
        along = np.array([math.cos(angle), math.sin(angle)])
        across = np.array([-along[1], along[0]])
        ta = np.linspace(-0.5, 0.5, ZONE_SAMPLES[0]) * scene.px(fingers.thickness_m)
        tc = np.linspace(-0.5, 0.5, ZONE_SAMPLES[1]) * scene.px(fingers.width_m)
        h, w = others.shape
        for side in (-1.0, 1.0):
            mid = centre + side * scene.px(fingers.stroke_m / 2 + fingers.thickness_m / 2) * along
            pts = mid + ta[:, None, None] * along + tc[None, :, None] * across
            u = np.clip(np.rint(pts[..., 0]).astype(int), 0, w - 1)
            v = np.clip(np.rint(pts[..., 1]).astype(int), 0, h - 1)
            zone = others[v, u]
            # a hole says nothing either way (the `truth` policy skips them too)
            if np.any(np.nan_to_num(zone, nan=0.0) > tips_m + 0.005):
                return False
        return True


def without(scene: Scene, blob: Blob) -> np.ndarray:
    """The height map with `blob`'s pixels as bare floor (where it will not be after a push)."""
    others = scene.heights.copy()
    others[blob.vs, blob.us] = 0.0
    return others


def rectangle_pixels(u: float, v: float, angle: float, short_px: float, long_px: float,
                     shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The pixels of a rotated rectangle (an ObjectTruth footprint: `short_px` along `angle`)."""
    along = np.array([math.cos(angle), math.sin(angle)])
    across = np.array([-along[1], along[0]])
    c = np.array([u, v])
    corners = [c + sa * short_px / 2 * along + sc * long_px / 2 * across for sa, sc in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.rint(np.array(corners)).astype(np.int32)], 1)
    vs, us = np.nonzero(mask)
    if us.size == 0:
        return np.array([int(round(u))]), np.array([int(round(v))])
    return us, vs
