"""The Policy interface and the Grasp it proposes."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from adapters.core.values import Observation, PushTarget, ToolTarget


@dataclass(frozen=True)
class Grasp:
    """A top-down parallel-jaw grasp in image pixels: centre (u, v), closing direction `angle`
    (radians in [0, pi), measured from +u towards +v), and the policy's score (higher is better)."""

    u: float
    v: float
    angle: float
    score: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "angle", self.angle % math.pi)


@dataclass(frozen=True)
class Push:
    """A straight push with the closed fingers, in image pixels: the fingertips go down at (u, v),
    `height_m` above the bin floor, and travel `length_m` (on the table) in the image direction
    `angle` (radians in [0, 2 pi), from +u towards +v: the way they move). `reason` says why the rule
    chose it (`wall`, `corner`, `too_wide`, ...); `object` names what it pushes where that is known.

    `press` (press and drag): the fingertips go down onto what lies under (u, v) until the force
    passes the world's press force, sink a few mm more and travel at that height, dragging the object
    by friction (what frees a ball pressed into a corner, where no start fits between it and the
    walls); `height_m` is then only the lowest they may go."""

    u: float
    v: float
    angle: float
    length_m: float
    height_m: float
    score: float = 0.0
    reason: str = ""
    object: str | None = None
    press: bool = False

    def __post_init__(self):
        object.__setattr__(self, "angle", self.angle % (2 * math.pi))


def push_target(push: Push, observation: Observation) -> PushTarget:
    """Where the tool goes for `push`: the table point under its start pixel (on the bin floor, so
    that the start need not lie on anything), `height_m` above the floor, moving along the table
    direction of its image angle. A press push keeps `press`: its z is then the floor clearance it
    may go down to (`height_m` above the floor), not the height it travels at."""
    cam = observation.camera
    depth = None
    if observation.depth is not None:
        u0, v0, u1, v1 = observation.search_region
        depth = floor_depth(observation.depth[v0:v1, u0:u1])
    if depth is None:
        depth = float(cam.pose[2, 3])
    x, y, floor_z = cam.pixel_to_table(push.u, push.v, depth)
    if push.press:
        # a press starts on the object's top: the table point is where the ray meets that top, not
        # the floor beyond it (a tall object's top is seen displaced outward)
        top = depth_near(observation, push.u, push.v)
        if top is not None and top < depth:
            x, y, _ = cam.pixel_to_table(push.u, push.v, top)
    return PushTarget(x, y, max(floor_z, 0.0) + push.height_m, cam.image_direction_to_yaw(push.angle), push.length_m,
                      push.press)


class PushRule(ABC):
    """Chooses a push for an observation where no grasp reaches the policy's bar (`[policy] push`).
    Construct without I/O."""

    #: reads the simulator's ground truth (Observation.scene), as the `truth` policy does
    needs_scene_truth: bool = False

    @abstractmethod
    def choose(self, observation: Observation) -> Push | None:
        """The push to make now, or None when no push would help."""


def open_fingers_inside(u, v, angle, span_px: float, region: tuple[int, int, int, int]):
    """Whether both ends of the open span (`span_px` along the closing direction `angle`, centred
    on (u, v)) fall inside `region`. Works on numbers and, broadcast, on numpy arrays."""
    u0, v0, u1, v1 = region
    du, dv = np.abs(0.5 * span_px * np.cos(angle)), np.abs(0.5 * span_px * np.sin(angle))
    return (u - du >= u0) & (u + du <= u1) & (v - dv >= v0) & (v + dv <= v1)


def fingers_in_bin(grasp: Grasp, observation: Observation) -> bool:
    """Whether the open fingers of `grasp` land inside the bin region. True when the span or the
    region is unknown."""
    span, region = observation.open_span_px, observation.bin_region
    if span is None or region is None:
        return True
    return bool(open_fingers_inside(grasp.u, grasp.v, grasp.angle, span, region))


FLOOR_BAND_M = 0.02
"""How far nearer than the far end of the bin's depths a pixel may read and still count as floor
when the floor is estimated: wider than the D435's noise on the floor at 1 m (2.4 mm RMS, so +-7 mm
at three sigmas; docs/calibration.md, "The camera"), narrower than the objects stand."""


def floor_depth(depth: np.ndarray) -> float | None:
    """The bin floor's depth in a bin-region depth image, None when no pixel has a depth.

    The floor is the farthest thing in the bin, but not its farthest reading: the 95th percentile
    of the depths (every 4th pixel's) lies past the floor by the sensor's noise (1.6 sigma: 4 mm for
    the simulated D435 at 1 m), which put one bare floor pixel in a hundred above a 1 cm gate. The
    floor is the median of the readings within FLOOR_BAND_M of that far end; with a noiseless
    camera it is the same depth."""
    sample = depth[::4, ::4]
    seen = sample[np.isfinite(sample) & (sample > 0)]
    if not seen.size:
        return None
    far = np.percentile(seen, 95)
    return float(np.median(seen[seen >= far - FLOOR_BAND_M]))


def above_floor(observation: Observation, u: np.ndarray, v: np.ndarray, min_height_m: float) -> np.ndarray:
    """Per centre (u, v): whether the depth there is at least `min_height_m` nearer than the bin floor,
    i.e. something stands there. All True when the frame has no depth (nothing to judge by)."""
    if observation.depth is None:
        return np.ones(np.shape(u), bool)
    u0, v0, u1, v1 = observation.search_region
    floor = floor_depth(observation.depth[v0:v1, u0:u1])
    if floor is None:
        return np.ones(np.shape(u), bool)
    ui = np.clip(np.rint(u).astype(int), 0, observation.width - 1)
    vi = np.clip(np.rint(v).astype(int), 0, observation.height - 1)
    d = observation.depth[vi, ui]
    return np.isfinite(d) & (d > 0) & (d < floor - min_height_m)


#: half-sides of the windows searched, nearest first, for a depth where the grasp pixel has none
HOLE_WINDOWS_PX = (2, 4, 8, 16)


def depth_near(observation: Observation, u: float, v: float) -> float | None:
    """The depth at pixel (u, v); where the sensor returned none there (0: a D435's hole beside an
    edge or on a metal lid), the median of the valid depths in the smallest window around it that
    has any. None when the frame has no depth or the holes reach past the largest window."""
    if observation.depth is None:
        return None
    d = observation.depth_at(u, v, default_m=0.0)
    if d > 0:
        return d
    ui = int(np.clip(round(u), 0, observation.width - 1))
    vi = int(np.clip(round(v), 0, observation.height - 1))
    for r in HOLE_WINDOWS_PX:
        patch = observation.depth[max(0, vi - r):vi + r + 1, max(0, ui - r):ui + r + 1]
        seen = patch[np.isfinite(patch) & (patch > 0)]
        if seen.size:
            return float(np.median(seen))
    return None


def tool_target(grasp: Grasp, observation: Observation, pick_height_m: float | None = None) -> ToolTarget:
    """Where the tool goes for `grasp`: the table point seen at its pixel (depth there, the nearest
    depth seen around a hole, or the camera's distance to the table where there is none: a hole is
    "no depth", not "far") and the jaws' yaw; with `pick_height_m`, the fingertips go to that
    height instead (x, y still from the point seen)."""
    cam = observation.camera
    depth = depth_near(observation, grasp.u, grasp.v)
    if depth is None:
        depth = float(cam.pose[2, 3])
    x, y, z = cam.pixel_to_table(grasp.u, grasp.v, depth)
    yaw = cam.image_angle_to_yaw(grasp.angle)
    if pick_height_m is not None:
        return ToolTarget(x, y, pick_height_m, yaw, at_height=True)
    return ToolTarget(x, y, z, yaw)


@dataclass(frozen=True)
class QualityMap:
    """What a dense policy thought of every place in the frame it ranked: `scores[k, i, j]` is the
    success probability of closing along angle bin k (policies/angles.py) at frame pixel
    (us[j], vs[i]). Only shown (the dashboard's overlay), never used to choose."""

    scores: np.ndarray    # (n_angles, rows, cols)
    us: np.ndarray        # (cols,) frame u of each column's centre
    vs: np.ndarray        # (rows,) frame v of each row's centre


@dataclass(frozen=True)
class Plan:
    grasps: list[Grasp]   # best first
    t_c_s: float          # wall clock from image in hand to ranking done
    quality: QualityMap | None = None   # the map behind the ranking, for policies that compute one


class Policy(ABC):
    """Ranks grasps for an observation. Construct without I/O; `load()` reads models."""

    name: str = ""
    #: an upper bound that reads the simulator's ground truth (Observation.scene): the runner asks
    #: the world for it, and a world that has none (a real cell) refuses the policy
    needs_scene_truth: bool = False
    #: the map the latest `rank()` computed (dense policies set it); `plan()` hands it on
    last_quality: QualityMap | None = None

    def load(self) -> None:
        pass

    def plan(self, observation: Observation) -> Plan:
        start = time.perf_counter()
        grasps = self.rank(observation)
        return Plan(grasps, time.perf_counter() - start, self.last_quality)

    @abstractmethod
    def rank(self, observation: Observation) -> list[Grasp]:
        """Candidate grasps, best first; an empty list means no grasp found."""
