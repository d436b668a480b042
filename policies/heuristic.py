"""The paper's heuristic baseline: segment objects against the white bin, grasp each at the centre
of its minimum-area rectangle, the jaws closing along the rectangle's short side.

    [policy]
    type = "heuristic"
    segment = "colour"     # "grey": the paper's rule alone

What counts as an object pixel (`segment`): `grey` — grey level at or below `threshold` (127), the
paper's rule, blind to light objects (yellow, white, pastel: a yellow box is grey ~205) on the
white bin; `colour` (default) — the paper's rule, or a channel more than `colour_delta` from the
bin's own colour (the median of the region: the floor dominates it), so every pixel the paper's
rule finds is still found; `depth` — more than `min_height_m` above the bin floor (the far end of
the region's depths), what a D435 sees whatever the colour.

One grasp per object, ranked by score: the blob's area relative to the largest blob, cut to
`square_score` of that for near-square blobs, whose rectangle has no short side to close across
(a ball, a box seen end-on), so an elongated object is tried first. The paper's code grasps the
largest contour; with no near-square blob the ranking is exactly that.

The closing direction comes from the edges of `cv2.boxPoints`, not from `minAreaRect`'s angle,
whose range and width/height convention changed between OpenCV versions (OpenCV 3 gave the angle
of whichever side lay in [-90 deg, 0); later versions use another range), so it does not depend on
the installed OpenCV.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from adapters.core.config import CellContext
from adapters.core.values import Observation
from policies.base import Grasp, Policy, floor_depth
from policies.config import PolicyConfig

#: the frame size the paper's area bounds were chosen for
REFERENCE_PIXELS = 1280 * 720


class HeuristicPolicyConfig(PolicyConfig):
    type: Literal["heuristic"] = "heuristic"
    threshold: int = Field(default=127, ge=0, le=255)
    """Grey level at or below which a pixel belongs to an object (the bin is white)."""
    min_area_px: float = Field(default=50.0, ge=0)
    """Contours with an area at or below this are noise; pixels of a 1280x720 frame, scaled with the frame."""
    max_area_px: float = Field(default=150000.0, gt=0)
    """Contours with an area at or above this are not one object (the bin's shadow, a wall)."""
    square_aspect: float = Field(default=0.8, gt=0, le=1)
    """A rectangle whose short/long side ratio is above this is near-square: its angle is arbitrary."""
    square_score: float = Field(default=0.2, ge=0, le=1)
    """The factor a near-square blob's score is multiplied by."""
    margin_px: int = Field(default=0, ge=0, le=500)
    """Pixels trimmed off each side of the bin region before segmenting (the walls' shading)."""
    segment: Literal["grey", "colour", "depth"] = "colour"
    """Which pixels are objects: `grey` (the paper's), `colour` (grey or unlike the bin), `depth`."""
    colour_delta: int = Field(default=40, ge=1, le=255)
    """`colour`: a channel this far from the bin's median colour makes a pixel an object."""
    min_height_m: float = Field(default=0.01, gt=0, le=0.5)
    """`depth`: a pixel this much nearer than the bin floor is an object."""
    edge: Literal["short", "rect_angle"] = "short"
    """Which side of the rectangle the jaws close along: `short` (the paper's text) or `rect_angle`
    (the paper's code: DeepClaw's cv2ClawMachine sends minAreaRect's own angle as the tool's yaw,
    which in the OpenCV 3 of the time is the side at an image angle in [-90, 0) degrees: the short
    side for about half of all orientations, the long one otherwise)."""

    @model_validator(mode="after")
    def _areas_ordered(self) -> "HeuristicPolicyConfig":
        if self.min_area_px >= self.max_area_px:
            raise ValueError(f"min_area_px ({self.min_area_px}) must be below max_area_px ({self.max_area_px})")
        return self


class HeuristicPolicy(Policy):
    name = "heuristic"

    def __init__(self, cfg: HeuristicPolicyConfig, context: CellContext):
        self.cfg = cfg

    def rank(self, observation: Observation) -> list[Grasp]:
        import cv2  # the only policy work that needs OpenCV; keeps `import policies...` light

        u0, v0, u1, v1 = self._region(observation)
        if u1 <= u0 or v1 <= v0:
            return []
        mask = self._mask(observation, u0, v0, u1, v1)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)

        scale = observation.width * observation.height / REFERENCE_PIXELS
        lo, hi = self.cfg.min_area_px * scale, self.cfg.max_area_px * scale
        blobs = []
        for contour in contours:
            area = cv2.contourArea(contour)
            if lo < area < hi:
                blobs.append((area, cv2.boxPoints(cv2.minAreaRect(contour))))
        if not blobs:
            return []
        largest = max(area for area, _ in blobs)
        grasps = []
        for area, corners in blobs:
            (cu, cv_), angle, aspect = across_short_edge(corners)
            if self.cfg.edge == "rect_angle":
                angle = opencv3_rect_angle(corners)
            score = area / largest
            if aspect > self.cfg.square_aspect:
                score *= self.cfg.square_score
            grasps.append(Grasp(cu + u0, cv_ + v0, angle, score=score))
        grasps.sort(key=lambda g: g.score, reverse=True)
        return grasps

    def _region(self, observation: Observation) -> tuple[int, int, int, int]:
        """The part of the frame to segment: the bin region less the margin, inside the frame."""
        h, w = observation.height, observation.width
        u0, v0, u1, v1 = observation.search_region
        m = self.cfg.margin_px
        return max(0, u0 + m), max(0, v0 + m), min(w, u1 - m), min(h, v1 - m)

    def _mask(self, observation: Observation, u0: int, v0: int, u1: int, v1: int) -> np.ndarray:
        """uint8, 255 where the region shows an object."""
        import cv2

        if self.cfg.segment == "depth":
            if observation.depth is None:
                raise ValueError("policy.segment = 'depth' needs a depth image; this camera gives none")
            depth = observation.depth[v0:v1, u0:u1]
            floor = floor_depth(depth)
            if floor is None:
                return np.zeros(depth.shape, np.uint8)
            return ((depth < floor - self.cfg.min_height_m) & (depth > 0)).astype(np.uint8) * 255
        rgb = observation.rgb[v0:v1, u0:u1]
        if rgb.dtype != np.uint8:
            rgb = np.clip(rgb, 0, 255).astype(np.uint8)
        grey = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        _, mask = cv2.threshold(grey, self.cfg.threshold, 255, cv2.THRESH_BINARY_INV)
        if self.cfg.segment == "colour":
            channels = cv2.split(rgb) if rgb.ndim == 3 else [rgb]
            for channel in channels:
                # a sparse sample is enough for the median and keeps this well inside the t_c budget
                level = float(np.median(channel[::4, ::4]))
                _, unlike = cv2.threshold(cv2.absdiff(channel, level), self.cfg.colour_delta, 255, cv2.THRESH_BINARY)
                mask = cv2.bitwise_or(mask, unlike)
        return mask


def across_short_edge(corners: np.ndarray) -> tuple[tuple[float, float], float, float]:
    """For the 4 corners of a rectangle (in order around it): its centre, the image angle of its
    short side in [0, pi) (the direction the jaws close in), and its short/long side ratio."""
    p = np.asarray(corners, dtype=float)
    e1, e2 = p[1] - p[0], p[2] - p[1]
    l1, l2 = float(np.hypot(*e1)), float(np.hypot(*e2))
    short, (ls, ll) = (e1, (l1, l2)) if l1 <= l2 else (e2, (l2, l1))
    angle = math.atan2(short[1], short[0]) % math.pi
    centre = p.mean(axis=0)
    return (float(centre[0]), float(centre[1])), angle, (ls / ll if ll > 0 else 1.0)


def opencv3_rect_angle(corners: np.ndarray) -> float:
    """The image angle in [0, pi) of the side OpenCV 3's minAreaRect reported its angle for: the
    side whose direction lies in [-90, 0) degrees, i.e. [pi/2, pi) modulo pi."""
    p = np.asarray(corners, dtype=float)
    for a, b in ((p[0], p[1]), (p[1], p[2])):
        angle = math.atan2(b[1] - a[1], b[0] - a[0]) % math.pi
        if angle >= math.pi / 2:
            return angle
    return math.pi / 2   # sides along the axes: OpenCV 3 reported -90 degrees
