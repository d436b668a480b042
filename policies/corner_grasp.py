"""Grasps across a corner (`[policy] corner_grasps`) for what is too wide for the open fingers
whichever way they close: the flat cracker box, 158 mm across its narrowest top-down side against
the soft fingers' 150 mm stroke, which neither a centred grasp nor a push takes (docs/results.md).

A line that cuts one of its corners at 45 degrees to both sides crosses it over a chord twice as
long as the chord's distance from the corner: closing along that line, the fingers land beyond the
two sides next to the corner and pinch it there. The soft fingers wrap the corner's edge and the box
hangs from it (benchmarks/corner_grasp.py measures how often it is held, in the open, at a wall and
in a bin corner, and against the chord's length).

The objects and their sides come from the push rule's view of the frame (policies/push_scene.py: the
depth image's objects, or the simulator's footprints for `truth`): an object with no closing
direction that fits (`GraspTest.fitting_angles`) gets a grasp at each corner of its minimum-area
rectangle whose open fingers land inside the bin and on nothing higher than the fingertips go.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from adapters.core.values import Observation
from policies.base import Grasp, open_fingers_inside
from policies.config import PolicyConfig
from policies.push import DEFAULT_STROKE_M, push_rule_for
from policies.push_scene import Blob, GraspTest, Scene, fingers_of, without


class CornerGrasps:
    """The corner grasps of a frame's too-wide objects, best first (the one with the most free
    floor around its landing zones first; the score is that share). Construct without I/O."""

    def __init__(self, cfg: PolicyConfig):
        self.cfg = cfg
        self.grasp_test = GraspTest(cfg.push_margin_m, cfg.push_insertion_m)
        # the push rule's view of the frame: the depth image's objects, or `truth`'s exact footprints
        self._view = push_rule_for(cfg)

    @property
    def needs_scene_truth(self) -> bool:
        return self._view.needs_scene_truth

    def grasps(self, observation: Observation) -> list[Grasp]:
        scene = self._view.scene(observation)
        if scene is None or not scene.blobs:
            return []
        fingers = fingers_of(observation, self.cfg.push_finger_thickness_m, DEFAULT_STROKE_M)
        span = fingers.span_px if fingers.span_px is not None else scene.px(fingers.stroke_m + 2 * fingers.thickness_m)
        focal_px = observation.camera.metres_to_pixels(1.0, 1.0)
        out = []
        for blob in scene.blobs:
            if blob.top_m <= self.cfg.push_min_height_m or self.grasp_test.fitting_angles(blob, scene, fingers):
                continue
            # its sides are seen at its top's distance from the camera, nearer than the floor
            chord_px = scene.px(self.cfg.corner_chord_m) / max(1.0 - blob.top_m * scene.px_per_m / focal_px, 0.5)
            tips = max(blob.top_m - self.grasp_test.insertion_m, 0.0)
            for centre, angle in corner_lines(blob, chord_px):
                if not open_fingers_inside(centre[0], centre[1], angle, span, scene.region):
                    continue
                # the fingers land beside the corner on floor, or on what stands lower than the tips go;
                # the object's own sides slant away from the chord's ends, under the fingers' inner
                # edge, where the soft fingers bend round them (benchmarks/corner_grasp.py: collisions)
                if not self.grasp_test._zones_clear(centre, angle, scene, fingers, without(scene, blob), tips):
                    continue
                free = _free_around(scene, centre, span, self.cfg.push_min_height_m)
                out.append(Grasp(float(centre[0]), float(centre[1]), angle, round(free, 4)))
        return sorted(out, key=lambda g: -g.score)


def corner_lines(blob: Blob, chord_px: float) -> list[tuple[np.ndarray, float]]:
    """Per corner of the blob's minimum-area rectangle: the centre of the chord `chord_px` long that
    cuts it at 45 degrees to both sides, and the closing direction along that chord (image angle in
    [0, pi))."""
    pts = np.stack([blob.us, blob.vs], axis=1).astype(np.float32)
    rect = cv2.minAreaRect(pts)
    corners = cv2.boxPoints(rect).astype(float)
    out = []
    for k in range(4):
        corner = corners[k]
        sides = [corners[(k + 1) % 4] - corner, corners[(k - 1) % 4] - corner]
        lengths = [float(np.hypot(*s)) for s in sides]
        if min(lengths) < 1.0:
            continue
        e1, e2 = sides[0] / lengths[0], sides[1] / lengths[1]
        inward = e1 + e2
        inward /= np.hypot(*inward)
        # the chord's ends lie chord/sqrt(2) from the corner along each side: inside both sides
        if chord_px / math.sqrt(2) > min(lengths):
            continue
        centre = corner + inward * chord_px / 2
        closing = np.array([-inward[1], inward[0]])
        out.append((centre, math.atan2(closing[1], closing[0]) % math.pi))
    return out


def _free_around(scene: Scene, centre: np.ndarray, span_px: float, object_m: float) -> float:
    """Share of free floor (depth seen, no higher than `object_m`) within half the open span of
    `centre`: where the arm's position error and the open fingers have room."""
    h, w = scene.heights.shape
    r = int(math.ceil(span_px / 2))
    ui, vi = int(round(centre[0])), int(round(centre[1]))
    ys, xs = np.mgrid[max(0, vi - r):min(h, vi + r + 1), max(0, ui - r):min(w, ui + r + 1)]
    keep = (xs - centre[0]) ** 2 + (ys - centre[1]) ** 2 <= r ** 2
    zone = scene.heights[ys[keep], xs[keep]]
    return float(np.mean(np.nan_to_num(zone, nan=1.0) <= object_m)) if zone.size else 0.0
