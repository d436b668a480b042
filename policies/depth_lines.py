"""What the depth image shows along straight lines through a grasp's centre: how far the object under
it runs each way. Two rules of the learned policies read it (policies/fcn/policy.py):

- `[policy] fit_check` (`fits_between_fingers`): along the closing line, the object must end within
  the open fingers;
- `[policy] centre_grasps` (`centred_on_object`): the grasp moves to the middle of the object's run,
  along the jaws and across them, so the fingers hold it under its centre of mass.

What counts as the object: the pixels higher than where the fingertips go (`insertion_m` under the top
seen at the centre, plus `TOLERANCE_M`), without a step of more than `STEP_M` between neighbouring
samples; a hole (no depth: the D435's holes lie beside step edges, where an object ends) ends it too.
"""

from __future__ import annotations

import numpy as np

from adapters.core.values import Observation
from policies.base import floor_depth

STEP_PX = 2.0          # spacing of the depth samples along a line
CENTRE_STEP_PX = 3.0   # the same for centring, which walks further: the centre is then within 1.5 px
TOLERANCE_M = 0.01     # above where the fingertips go by more than this: the fingers would land on it
STEP_M = 0.015         # a depth step larger than this between samples 2 px apart is another object's edge
                       # (the D435's noise is 2-5 mm at 1 m; a lying bottle's curve, 1-3 mm per sample)
BLOCK = 8            # samples walked at a time per line, before the lines that ended are dropped
MAX_RUN_M = 0.30       # the longest object of the sets is 25 cm: a run this long is a pile, not an object


class Lines:
    """The frame's depth and floor, and per grasp centre the top seen there and the level the fingertips
    go to; None from `of` where the frame has no depth or no floor."""

    def __init__(self, observation: Observation, depth: np.ndarray, floor: float, u: np.ndarray,
                 v: np.ndarray, insertion_m: float):
        self.depth, self.floor = depth, floor
        h, w = depth.shape
        self.shape = (h, w)
        centre = depth[np.clip(np.rint(v).astype(int), 0, h - 1), np.clip(np.rint(u).astype(int), 0, w - 1)]
        self.known = np.isfinite(centre) & (centre > 0)
        self.top = np.where(self.known, floor - centre, 0.0)
        self.level = np.maximum(self.top - insertion_m, 0.0) + TOLERANCE_M
        # pixels per metre at the top's distance from the camera
        self.px_per_m = observation.camera.metres_to_pixels(1.0, 1.0) / np.maximum(floor - self.top, 1e-3)

    @classmethod
    def of(cls, observation: Observation, u: np.ndarray, v: np.ndarray, insertion_m: float) -> "Lines | None":
        if observation.depth is None or np.size(u) == 0:
            return None
        u0, v0, u1, v1 = observation.search_region
        floor = floor_depth(observation.depth[v0:v1, u0:u1])
        if floor is None:
            return None
        return cls(observation, observation.depth, floor, u, v, insertion_m)

    def run(self, u: np.ndarray, v: np.ndarray, angle: np.ndarray, limit_px: float, continuous: bool,
            step_px: float = STEP_PX) -> tuple[np.ndarray, np.ndarray]:
        """Per line (centre (u, v), image direction `angle`): how far the object runs from the centre
        towards -angle and towards +angle, in pixels (inf past `limit_px`), sampled every `step_px`.
        With `continuous`, a depth step of more than STEP_M between samples also ends it. The lines are
        walked BLOCK samples at a time, and a block only for the lines whose run has not ended."""
        h, w = self.shape
        steps = np.arange(step_px, limit_px + step_px, step_px)
        u, v, angle = (np.ravel(x) for x in np.broadcast_arrays(u, v, angle))
        centre = np.where(self.known, self.floor - self.top, np.nan).ravel()
        level = np.broadcast_to(self.level, self.known.shape).ravel()
        ends = []
        for side in (-1.0, 1.0):
            end = np.full(u.shape, np.inf)
            active = np.arange(u.size)
            prev = centre
            for b0 in range(0, steps.size, BLOCK):
                if active.size == 0:
                    break
                block = steps[b0:b0 + BLOCK]
                c, s = side * np.cos(angle[active])[:, None], side * np.sin(angle[active])[:, None]
                su, sv = u[active, None] + block * c, v[active, None] + block * s
                d = self.depth[np.clip(np.rint(sv).astype(int), 0, h - 1), np.clip(np.rint(su).astype(int), 0, w - 1)]
                on = np.isfinite(d) & (d > 0) & (self.floor - d > level[active, None])
                if continuous:
                    before = np.concatenate([prev[active, None] if prev is centre else prev[:, None], d[:, :-1]], axis=1)
                    on &= np.abs(d - before) <= STEP_M
                ended = ~on.all(axis=1)
                end[active[ended]] = block[np.argmin(on[ended], axis=1)]
                active, prev = active[~ended], d[~ended, -1]
            ends.append(end.reshape(self.known.shape))
        return ends[0], ends[1]


def fits_between_fingers(observation: Observation, u: np.ndarray, v: np.ndarray, angle: np.ndarray,
                         margin_m: float, insertion_m: float) -> np.ndarray:
    """Per grasp: whether what stands under its centre fits between the open fingers, judged on the
    depth image along its closing line: the object's run (above) must end within the stroke less
    `margin_m` a side. A flat cracker box (158 mm) under 150 mm fingers, or two objects touching along
    the line, do not fit, and the fingers would come down on them. All True where the frame has no
    depth or does not say which fingers are mounted."""
    u, v, angle = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(angle, float))
    lines = Lines.of(observation, u, v, insertion_m) if observation.gripper is not None else None
    if lines is None:
        return np.ones(u.shape, bool)
    room_px = (observation.gripper.stroke_m - 2 * margin_m) * lines.px_per_m
    minus, plus = lines.run(u, v, angle, float(np.max(room_px)), continuous=False)
    return ~lines.known | (minus + plus <= room_px)


def centred_on_object(observation: Observation, u: np.ndarray, v: np.ndarray, angle: np.ndarray,
                      insertion_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Per grasp: its centre moved to the middle of the object under it, first along the jaws (the
    line across the closing direction: where a long object's mass is balanced between the fingers),
    then along the closing line (the object midway between the open fingers). Where a run is longer
    than MAX_RUN_M end to end (a pile, not an object), or the centre has no depth, the grasp stays
    where it is along that line. The frame without depth: every grasp as it is."""
    u, v, angle = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(angle, float))
    u, v = u.copy(), v.copy()
    first = Lines.of(observation, u, v, insertion_m)
    if first is None:
        return u, v
    for direction in (angle + np.pi / 2, angle):
        # the same frame and floor for both passes; only the centres moved
        lines = Lines(observation, first.depth, first.floor, u, v, insertion_m)
        longest_px = MAX_RUN_M * lines.px_per_m
        minus, plus = lines.run(u, v, direction, float(np.max(longest_px)), continuous=True, step_px=CENTRE_STEP_PX)
        ok = lines.known & (minus + plus <= longest_px)
        shift = np.where(ok, (plus - minus) / 2, 0.0)
        u, v = u + shift * np.cos(direction), v + shift * np.sin(direction)
    return u, v
