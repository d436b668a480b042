"""Did a push move anything? Judged from the camera alone, as a real cell must: the depth of the
frames before and after the push inside the corridor it swept (its start to its end, a tool's width
either side, and beyond its end, where what it drove ends up).

A pixel counts as changed where both frames have a depth there and they differ by more than
`DEPTH_CHANGE_M` (about four times the D435's RMS depth error at 1 m, 2.4 mm: docs/calibration.md),
or, on a frame with no depth, where the grey level moved by more than `GREY_CHANGE`. The push moved
something when at least `MIN_CHANGED_SHARE` of the corridor (and `MIN_CHANGED_PX` pixels) changed.
"""

from __future__ import annotations

import math

import numpy as np

from adapters.core.values import Observation
from controller.cycle.records import ChosenPush

DEPTH_CHANGE_M = 0.01
GREY_CHANGE = 30
HALF_WIDTH_M = 0.05      # either side of the push's line: the closed fingers' half-width and the object it meets
BEYOND_END_M = 0.10      # past its end: an object driven ahead of the fingers rests up to its own size further on
MIN_CHANGED_SHARE = 0.02
MIN_CHANGED_PX = 30


def corridor_mask(observation: Observation, chosen: ChosenPush) -> np.ndarray:
    """The pixels of the frame the push swept, as a boolean image."""
    cam, push = observation.camera, chosen.push
    depth_m = max(float(cam.pose[2, 3]) - chosen.target.z_m, 0.1)
    px = cam.metres_to_pixels(1.0, depth_m)
    along = np.array([math.cos(push.angle), math.sin(push.angle)])
    across = np.array([-along[1], along[0]])
    start = np.array([push.u, push.v]) - along * HALF_WIDTH_M * px
    end = np.array([push.u, push.v]) + along * (push.length_m + BEYOND_END_M) * px
    half = HALF_WIDTH_M * px
    h, w = observation.height, observation.width
    u0, u1 = (int(max(0, math.floor(min(start[0], end[0]) - half))), int(min(w, math.ceil(max(start[0], end[0]) + half) + 1)))
    v0, v1 = (int(max(0, math.floor(min(start[1], end[1]) - half))), int(min(h, math.ceil(max(start[1], end[1]) + half) + 1)))
    mask = np.zeros((h, w), bool)
    if u0 >= u1 or v0 >= v1:
        return mask
    vv, uu = np.mgrid[v0:v1, u0:u1]
    rel_u, rel_v = uu - start[0], vv - start[1]
    t = rel_u * along[0] + rel_v * along[1]
    s = rel_u * across[0] + rel_v * across[1]
    mask[v0:v1, u0:u1] = (t >= 0) & (t <= np.linalg.norm(end - start)) & (np.abs(s) <= half)
    return mask


def changed_share(before: Observation, after: Observation, chosen: ChosenPush) -> tuple[float, int]:
    """The share and the count of the corridor's pixels that changed between the two frames."""
    mask = corridor_mask(before, chosen)
    total = int(mask.sum())
    if total == 0 or before.rgb.shape != after.rgb.shape:
        return 0.0, 0
    if before.depth is not None and after.depth is not None:
        a, b = before.depth[mask], after.depth[mask]
        seen = np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)
        changed = int((np.abs(a - b) > DEPTH_CHANGE_M)[seen].sum())
    else:
        grey_a = before.rgb[mask].astype(np.int16).mean(axis=-1)
        grey_b = after.rgb[mask].astype(np.int16).mean(axis=-1)
        changed = int((np.abs(grey_a - grey_b) > GREY_CHANGE).sum())
    return changed / total, changed


def push_moved(before: Observation, after: Observation, chosen: ChosenPush) -> bool:
    share, count = changed_share(before, after, chosen)
    return share >= MIN_CHANGED_SHARE and count >= MIN_CHANGED_PX
