"""Where to push (issue 24): for the objects no top-down grasp can take now, a straight push of the
closed fingers that leaves them where one can.

An object needs a push when no closing direction takes it (policies/push_scene.py, `GraspTest`):

- `corner` / `wall`: it fits between the open fingers, but wherever they fit around it the open span
  reaches past the bin region (a ball within half the 22 cm span of two walls), or lands on
  something higher;
- `crowded`: the same, with no wall near: neighbours block every landing zone;
- `too_wide`: nothing fits, its narrowest side is wider than the stroke (the flat cracker box,
  158 mm against 150 mm).

Candidate pushes for such an object: 32 directions of travel, for each a fan of starts across the
direction, just clear of the object behind it. A candidate is kept only when the closed fingertips
can go down at its start (their footprint, a disc that covers the closed pads at any yaw, inside the
bin region and on floor that has a depth everywhere and nothing higher than the push height), it
ends with that footprint inside the region too, and the first thing the footprint meets on its way
is this object, head-on enough to drive it (contact normal within 60 degrees of the travel).

Where the object goes is predicted with the simplest contact model that gets the walls right: it
moves along the contact normal by the travel left after contact, times the normal's share of the
travel, and a wall stops it (the prediction is clamped into the region, so an object pushed into a
wall slides along it: how a ball leaves a corner when no fingertip fits between it and the walls).

Ranking, most important first: the object is predicted graspable after the push; it ends farther
from the walls it was near; the start's surroundings are clear; the object is exposed (free floor
around it). A `too_wide` object cannot become graspable by sliding: it is pushed against a wall off
its centre, which turns it and may stand it on its side (Bin-picking practice, shared notes).

For a `corner` or `wall` object the rule also offers a press and drag (policies/push_drag.py: the
fingertips press on its top and drag it away from the walls), which ranks above the plain pushes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from adapters.core.values import Observation
from policies.base import Push, PushRule
from policies.config import PolicyConfig
from policies.push_drag import drag_candidates
from policies.push_scene import (Blob, Fingers, GraspTest, Scene, fingers_of, height_map,
                                 rectangle_pixels, segment, without)

DEFAULT_STROKE_M = 0.15          # when the observation does not say which fingers are mounted
DIRECTIONS = 32                  # directions of travel tried, every 11.25 degrees
OFFSETS = 9                      # starts across each direction
MIN_CONTACT_COS = 0.5            # a contact normal more than 60 degrees off the travel lets the object slip by
MAX_HOLE_SHARE = 0.02            # a start footprint may have this share of pixels without depth (noise)
MIN_TRAVEL_M = 0.03              # a push shortened to stay in the bin must still move the object 3 cm
MIN_GAIN = 0.05                  # a push must take a wall-bound object this far from the walls (half spans)
KINDS = ("plain", "press")       # a straight push from beside the object; a press and drag (push_drag.py)
CONTACT_STRIDE = 2               # every 2nd object pixel is enough to find the first contact (2 mm at 1 m)


@dataclass
class _Candidate:
    push: Push
    score: float


class GeometricPush(PushRule):
    """The push rule on the depth image alone (a real cell's frames too)."""

    needs_scene_truth = False

    def __init__(self, cfg: PolicyConfig, kinds: tuple[str, ...] = KINDS):
        self.cfg = cfg
        self.grasp_test = GraspTest(cfg.push_margin_m, cfg.push_insertion_m)
        self.kinds = kinds        # which primitives it offers (benchmarks/push_rule.py compares them alone)

    def choose(self, observation: Observation) -> Push | None:
        scene = self.scene(observation)
        if scene is None or not scene.blobs:
            return None
        fingers = fingers_of(observation, self.cfg.push_finger_thickness_m, DEFAULT_STROKE_M)
        best: _Candidate | None = None
        for blob in scene.blobs:
            for cand in _Planner(self.cfg, scene, fingers, self.grasp_test, blob).candidates(self.kinds):
                if best is None or cand.score > best.score:
                    best = cand
        return best.push if best is not None else None

    def scene(self, observation: Observation) -> Scene | None:
        return segment(observation, self.cfg.push_min_height_m, self.cfg.push_min_area_m2)


class TruthPush(GeometricPush):
    """The same rule on the simulator's exact poses: the objects are the footprints of
    Observation.scene and the heights the simulator's own depth (Observation.true_depth). The
    ceiling for push-and-grasp, beside the `truth` policy. Without ground truth (it is asked for only
    with `truth`) it falls back to the depth image."""

    needs_scene_truth = True

    def scene(self, observation: Observation) -> Scene | None:
        if observation.scene is None:
            return super().scene(observation)
        depth = observation.true_depth if observation.true_depth is not None else observation.depth
        found = height_map(observation, depth) if depth is not None else None
        if found is None:
            return None
        heights, px_per_m = found
        labels = np.zeros(heights.shape, np.int32)
        blobs = []
        for obj in observation.scene:
            if obj.pixels <= 0:
                continue
            us, vs = rectangle_pixels(obj.u, obj.v, obj.angle, obj.short_m * px_per_m, obj.long_m * px_per_m, heights.shape)
            inside = np.isfinite(heights[vs, us])
            us, vs = us[inside], vs[inside]
            if us.size == 0:
                continue
            label = len(blobs) + 1
            labels[vs, us] = label
            top = float(np.nanmax(heights[vs, us]))
            blobs.append(Blob(label, us, vs, top, obj.name))
        return Scene(observation.search_region, heights, labels, blobs, px_per_m)


def push_rule_for(policy_cfg: PolicyConfig) -> PushRule:
    """The push rule for a `[policy]` section: the ceiling's for `truth`, the depth rule otherwise."""
    return TruthPush(policy_cfg) if getattr(policy_cfg, "type", None) == "truth" else GeometricPush(policy_cfg)


class _Planner:
    """The candidate pushes for one object."""

    def __init__(self, cfg: PolicyConfig, scene: Scene, fingers: Fingers, test: GraspTest, blob: Blob):
        self.cfg, self.scene, self.fingers, self.test, self.blob = cfg, scene, fingers, test, blob
        self.c = blob.centre
        along, across = fingers.tip_half_m()
        # the footprint is a capsule: caps of the half width across the travel, `reach` ahead of and
        # behind the tip's centre (the closed pads' rectangle, rounded)
        self.r_tip = scene.px(across)
        self.reach = scene.px(along - across)
        self.r_clear = self.r_tip + scene.px(cfg.push_clearance_m)
        self.length = scene.px(cfg.push_length_m)
        self.min_length = scene.px(MIN_TRAVEL_M)
        self.angles = test.fitting_angles(blob, scene, fingers)
        self.others = without(scene, blob)
        span = fingers.span_px if fingers.span_px is not None else scene.px(fingers.stroke_m + 2 * fingers.thickness_m)
        self.half_span = span / 2
        u0, v0, u1, v1 = scene.region
        # how far the object's pixels reach from its centre: a wall stops it there
        self.lo = self.c - np.array([blob.us.min(), blob.vs.min()])
        self.hi = np.array([blob.us.max(), blob.vs.max()]) - self.c
        self.box = (np.array([u0, v0]) + self.lo, np.array([u1 - 1, v1 - 1]) - self.hi)

    def reason(self) -> str | None:
        """Why the object needs a push, or None when a grasp can take it now (or it is too low to push)."""
        if self.blob.top_m <= self.cfg.push_height_m:
            return None           # the fingertips would pass over it
        if not self.angles:
            return "too_wide" if self.cfg.push_too_wide else None
        if self.test.graspable_at(self.blob, self.c, self.scene, self.fingers, self.angles, self.others):
            return None
        walls = self._near_walls(self.c)
        return "corner" if len(walls) >= 2 else "wall" if walls else "crowded"

    def candidates(self, kinds: tuple[str, ...] = ("plain", "press")) -> list[_Candidate]:
        reason = self.reason()
        if reason is None:
            return []
        contacts = self._contact_pixels()
        if contacts is None:
            return []
        exposure = self._exposure()
        out = drag_candidates(self, reason, exposure, _Candidate) if "press" in kinds else []
        if "plain" not in kinds:
            return out
        for k in range(DIRECTIONS):
            angle = 2 * math.pi * k / DIRECTIONS
            d = np.array([math.cos(angle), math.sin(angle)])
            p = np.array([-d[1], d[0]])
            behind, _ = self.blob.extents(angle)
            left, right = self.blob.extents(angle + math.pi / 2)
            for o in np.linspace(-(right + 0.7 * self.r_tip), left + 0.7 * self.r_tip, OFFSETS):
                start = self.c - (behind + self.reach + self.r_clear + 1.0) * d + o * p
                cand = self._evaluate(reason, angle, d, start, contacts, exposure)
                if cand is not None:
                    out.append(cand)
        return out

    # ------------------------------------------------------------ one candidate
    def _evaluate(self, reason, angle, d, start, contacts, exposure) -> _Candidate | None:
        if not self._disc_inside(start - self.reach * d):
            return None
        # the push stops short where its full length would take the fingertips out of the region
        length = min(self.length, self._room(start + self.reach * d, d))
        if length < self.min_length:
            return None
        if not self._start_clear(start, d):
            return None
        hit = self._first_contact(start + self.reach * d, d, contacts, length)
        if hit is None:
            return None
        travel, normal, label = hit
        if label != self.blob.label:
            return None           # it would push something else first
        cos = float(normal @ d)
        if cos < MIN_CONTACT_COS:
            return None
        if length - travel < self.min_length:
            return None           # too little of the push left after contact to move it
        moved = np.clip(self.c + (length - travel) * cos * normal, *self.box)
        clear = self._ring_free(start, d)
        if reason == "too_wide":
            # to turn it: off its centre (torque about it) and against a wall (which holds its near side)
            rel = self.c - start
            lever = abs(float(d[0] * rel[1] - d[1] * rel[0])) / max(self.r_tip + self.lo.max(), 1.0)
            at_wall = float(np.any(np.isclose(moved, self.box[0], atol=1.0) | np.isclose(moved, self.box[1], atol=1.0)))
            score = 2.0 * at_wall + min(lever, 1.0) + clear + exposure
        else:
            after = self.test.graspable_at(self.blob, moved, self.scene, self.fingers, self.angles, self.others)
            gain = self._wall_gain(moved)
            if not after and gain < MIN_GAIN:
                return None       # it would stay where no grasp takes it
            score = 4.0 * after + 2.0 * gain - self._into_walls(normal) + clear + exposure + 0.5 * cos
        push = Push(float(start[0]), float(start[1]), angle, float(length / self.scene.px_per_m), self.cfg.push_height_m,
                    round(score, 4), reason, self.blob.name)
        return _Candidate(push, score)

    def _room(self, point: np.ndarray, d: np.ndarray) -> float:
        """How far a cap at `point` may travel along `d` and stay inside the region, px."""
        u0, v0, u1, v1 = self.scene.region
        r = self.r_tip
        lo, hi = np.array([u0 + r, v0 + r]), np.array([u1 - 1 - r, v1 - 1 - r])
        room = math.inf
        for axis in (0, 1):
            if d[axis] > 1e-9:
                room = min(room, (hi[axis] - point[axis]) / d[axis])
            elif d[axis] < -1e-9:
                room = min(room, (lo[axis] - point[axis]) / d[axis])
        return max(room, 0.0)

    def _disc_inside(self, point: np.ndarray) -> bool:
        u0, v0, u1, v1 = self.scene.region
        r = self.r_tip
        return u0 + r <= point[0] <= u1 - 1 - r and v0 + r <= point[1] <= v1 - 1 - r

    def _capsule(self, point: np.ndarray, d: np.ndarray, radius: float) -> np.ndarray:
        """The heights (NaN: holes) within `radius` of the footprint's axis: `reach` either side of
        `point` along `d`."""
        h, w = self.scene.heights.shape
        r = int(math.ceil(radius + self.reach))
        ui, vi = int(round(point[0])), int(round(point[1]))
        ys, xs = np.mgrid[max(0, vi - r):min(h, vi + r + 1), max(0, ui - r):min(w, ui + r + 1)]
        du, dv = xs - point[0], ys - point[1]
        t = np.clip(du * d[0] + dv * d[1], -self.reach, self.reach)
        keep = (du - t * d[0]) ** 2 + (dv - t * d[1]) ** 2 <= radius ** 2
        return self.scene.heights[ys[keep], xs[keep]]

    def _start_clear(self, start: np.ndarray, d: np.ndarray) -> bool:
        """The fingertips can go down here: depth nearly everywhere under them (a hole is not known
        to be free floor) and nothing higher than where they stop."""
        zone = self._capsule(start, d, self.r_clear)
        if zone.size == 0:
            return False
        holes = ~np.isfinite(zone)
        if holes.mean() > MAX_HOLE_SHARE:
            return False
        return bool(np.all(zone[~holes] <= self.cfg.push_height_m))

    def _ring_free(self, start: np.ndarray, d: np.ndarray) -> float:
        """Share of free floor (depth seen, below the object threshold) within twice the footprint: a
        start with room around it survives the arm's position error."""
        zone = self._capsule(start, d, 2 * self.r_clear)
        return float(np.mean(np.nan_to_num(zone, nan=1.0) <= self.cfg.push_min_height_m)) if zone.size else 0.0

    def _contact_pixels(self):
        """Every object pixel the fingertips would meet: what stands above the push height."""
        labels = self.scene.labels
        heights = np.nan_to_num(self.scene.heights, nan=0.0)
        vs, us = np.nonzero((labels > 0) & (heights > self.cfg.push_height_m))
        if self.blob.us.size and not np.any(labels[vs, us] == self.blob.label):
            return None
        vs, us = vs[::CONTACT_STRIDE], us[::CONTACT_STRIDE]
        return us.astype(float), vs.astype(float), labels[vs, us]

    def _first_contact(self, start, d, contacts, length):
        """(travel to contact, contact normal, label met) for the fingertip disc moving from `start`
        along `d`, or None when it meets nothing within the push."""
        us, vs, labels = contacts
        ru, rv = us - start[0], vs - start[1]
        t = ru * d[0] + rv * d[1]
        lat = -ru * d[1] + rv * d[0]
        hit = (np.abs(lat) < self.r_tip) & (t > -self.r_tip)
        if not np.any(hit):
            return None
        reach = t[hit] - np.sqrt(self.r_tip ** 2 - lat[hit] ** 2)
        i = int(np.argmin(reach))
        travel = float(reach[i])
        if travel > length:
            return None
        centre = start + max(travel, 0.0) * d
        q = np.array([us[hit][i], vs[hit][i]])
        normal = q - centre
        n = float(np.hypot(*normal))
        normal = d if n < 1e-6 else normal / n
        return max(travel, 0.0), normal, int(labels[hit][i])

    # ------------------------------------------------------------ the object's place
    def _wall_distances(self, centre: np.ndarray) -> np.ndarray:
        u0, v0, u1, v1 = self.scene.region
        return np.array([centre[0] - u0, u1 - centre[0], centre[1] - v0, v1 - centre[1]])

    def _near_walls(self, centre: np.ndarray) -> list[int]:
        """The walls within half the open span of the object's centre: grasps across them cannot land."""
        return [i for i, dist in enumerate(self._wall_distances(centre)) if dist < self.half_span]

    def _wall_gain(self, moved: np.ndarray) -> float:
        """How much farther from the walls it ends, in half spans (only nearness up to half a span counts)."""
        before = np.minimum(self._wall_distances(self.c), self.half_span)
        after = np.minimum(self._wall_distances(moved), self.half_span)
        return float(np.sum(after - before) / self.half_span)

    def _into_walls(self, normal: np.ndarray) -> float:
        """How much of the push drives the object into the walls it is near: the prediction lets it
        slide along a wall unhindered, friction with the wall does not; so a push away from every wall
        ranks above one that slides it along a wall."""
        inward = {0: (1.0, 0.0), 1: (-1.0, 0.0), 2: (0.0, 1.0), 3: (0.0, -1.0)}
        return float(sum(max(0.0, -(normal @ np.array(inward[w]))) for w in self._near_walls(self.c)))

    def _exposure(self) -> float:
        """Share of free floor in a fingertip-wide ring around the object: the most exposed first."""
        mask = (self.scene.labels == self.blob.label).astype(np.uint8)
        size = 2 * int(round(self.r_tip)) + 1
        ring = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))) > mask
        heights = self.scene.heights[ring]
        return float(np.mean(np.nan_to_num(heights, nan=1.0) <= self.cfg.push_min_height_m)) if heights.size else 0.0
