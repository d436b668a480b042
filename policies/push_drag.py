"""Press and drag candidates (issue 24's second primitive) for an object pressed into a corner or
against a wall, where no start for a plain push fits between it and the walls.

The closed fingertips come down on the object's top (its highest region, where their footprint lies
on it and nothing higher stands beside it), press it lightly and travel toward the bin's interior,
dragging it by friction: away from the walls it is near (a corner: the diagonal away from both; a
wall: straight away from it), and a few directions around that.

How far it goes is the measured share of the travel (DRAG_SHARE): a ball pressed at its top rolls,
its centre at half the fingertip's speed (rolling without slip); benchmarks/push_rule.py measured
about half for the balls, the apple and the orange in the pybullet cell. The travel is what brings its
centre beyond half the open span from those walls (plus the grasp margin), between DRAG_MIN_M and
DRAG_MAX_M, and never takes the footprint out of the bin region. A drag whose object would run into
another object on its way is not offered.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from policies.base import Push

# the planner and the candidate are push.py's (_Planner, _Candidate): typed Any here, since push.py
# imports this module and a name imported back would close a circle (tests/test_layers.py)
Planner = Any
Candidate = Any

DRAG_MIN_M = 0.05                 # shorter drags barely move it (the start's press takes some of it)
DRAG_MAX_M = 0.15                 # longer ones reach the far side of a small pile
DRAG_SHARE = 0.5                  # of the travel its centre follows (measured, see the module's docstring)
DRAG_TURNS_DEG = (0.0, -22.5, 22.5, -45.0, 45.0)   # directions tried around straight away from the walls
TOP_BAND_M = 0.01                 # the object's top region: within this of its highest point
MIN_OWN_SHARE = 0.7               # of the footprint that must be this object's pixels
PATH_STEPS = 8                    # positions along the drag at which its footprint is checked
#: added to a drag's score, above the plain push's whole graspable-after term, so a drag, where one is
#: offered, ranks first: benchmarks/push_rule.py (docs/calibration.md) left 17 of 24 dragged objects
#: graspable with the arm's default error against 7 of 20 plain pushes, 16 of which the force guard stopped
PRESS_BONUS = 5.0
PRESS_LOWEST_M = 0.008            # the lowest a press may go: the worlds' floor clearance (each floors it at its own)
#: the inward direction of each wall (u0, u1, v0, v1), as push.py numbers them
INWARD = np.array([(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)])


def drag_candidates(planner: Planner, reason: str, exposure: float, candidate) -> list[Candidate]:
    """The press-and-drag candidates for the planner's object (`reason` corner or wall); `candidate`
    builds a scored candidate from a Push."""
    if reason not in ("corner", "wall"):
        return []
    walls = planner._near_walls(planner.c)
    away = INWARD[walls].sum(axis=0)
    if not walls or np.hypot(*away) < 1e-9:
        return []                 # between two opposite walls: no way out across them
    start = _top(planner)
    if start is None:
        return []
    base = math.atan2(away[1], away[0])
    out = []
    for turn in DRAG_TURNS_DEG:
        angle = (base + math.radians(turn)) % (2 * math.pi)
        found = _evaluate(planner, reason, walls, start, angle, exposure, candidate)
        if found is not None:
            out.append(found)
    return out


def _top(planner: Planner) -> np.ndarray | None:
    """Where the fingertips press: the centre of the object's top region, when their footprint there
    is mostly the object and nothing beside it stands higher than the object's top region."""
    blob, scene = planner.blob, planner.scene
    heights = scene.heights[blob.vs, blob.us]
    high = np.nan_to_num(heights, nan=-1.0) >= blob.top_m - TOP_BAND_M
    if not np.any(high):
        return None
    start = np.array([blob.us[high].mean(), blob.vs[high].mean()])
    # a tall object's top is seen displaced outward (the camera looks down from over the bin's
    # centre), so beside a wall it can lie where a floor-level footprint would not fit: press a
    # little inward of it instead, still on the object
    u0, v0, u1, v1 = scene.region
    r = planner.r_tip
    start = np.clip(start, [u0 + r, v0 + r], [u1 - 1 - r, v1 - 1 - r])
    if scene.labels[int(round(start[1])), int(round(start[0]))] != blob.label:
        return None
    h, w = scene.heights.shape
    r = int(math.ceil(planner.r_tip + planner.reach))
    ui, vi = int(round(start[0])), int(round(start[1]))
    ys, xs = np.mgrid[max(0, vi - r):min(h, vi + r + 1), max(0, ui - r):min(w, ui + r + 1)]
    # the footprint at any yaw: a disc of the capsule's half length (the drag direction is not yet known)
    keep = (xs - start[0]) ** 2 + (ys - start[1]) ** 2 <= (planner.r_tip + planner.reach) ** 2
    labels, zone = scene.labels[ys[keep], xs[keep]], scene.heights[ys[keep], xs[keep]]
    if np.mean(labels == blob.label) < MIN_OWN_SHARE:
        return None
    beside = np.nan_to_num(zone[labels != blob.label], nan=0.0)
    if np.any(beside > blob.top_m - TOP_BAND_M):
        return None               # something as high beside it: the fingertips would land on that
    return start


def _evaluate(planner: Planner, reason: str, walls: list[int], start: np.ndarray, angle: float,
              exposure: float, candidate) -> Candidate | None:
    d = np.array([math.cos(angle), math.sin(angle)])
    scene = planner.scene
    # the travel that takes the centre beyond half the open span (and the margin) from each near wall
    target = planner.half_span + scene.px(planner.cfg.push_margin_m)
    dist = planner._wall_distances(planner.c)
    need = 0.0
    for wall in walls:
        along = float(INWARD[wall] @ d)
        if along > 1e-6:
            need = max(need, (target - dist[wall]) / (along * DRAG_SHARE))
        elif dist[wall] < target:
            need = math.inf       # it cannot leave this wall this way: as far as a drag goes
    length = float(np.clip(need, scene.px(DRAG_MIN_M), scene.px(DRAG_MAX_M)))
    length = min(length, planner._room(start + planner.reach * d, d))
    if length < scene.px(DRAG_MIN_M):
        return None
    moved = np.clip(planner.c + DRAG_SHARE * length * d, *planner.box)
    if not _path_clear(planner, moved, d):
        return None
    after = planner.test.graspable_at(planner.blob, moved, scene, planner.fingers, planner.angles, planner.others)
    gain = planner._wall_gain(moved)
    if not after and gain < 0.05:
        return None
    # the plain push's ranking terms (a clear path, head-on), plus the measured preference
    score = 4.0 * after + 2.0 * gain - planner._into_walls(d) + 1.0 + exposure + 0.5 + PRESS_BONUS
    push = Push(float(start[0]), float(start[1]), angle, float(length / scene.px_per_m), PRESS_LOWEST_M,
                round(score, 4), reason, planner.blob.name, press=True)
    return candidate(push, score)


def _path_clear(planner: Planner, moved: np.ndarray, d: np.ndarray) -> bool:
    """Whether the object's footprint, carried from where it is to `moved`, meets no other object."""
    blob, labels = planner.blob, planner.scene.labels
    h, w = labels.shape
    shift = moved - planner.c
    # other objects only: the unlabelled rim of its own depth edge (and floor noise) is no obstacle
    for f in np.linspace(0.0, 1.0, PATH_STEPS + 1)[1:]:
        u = np.clip(np.rint(blob.us + f * shift[0]).astype(int), 0, w - 1)
        v = np.clip(np.rint(blob.vs + f * shift[1]).astype(int), 0, h - 1)
        met = labels[v, u]
        if np.any((met > 0) & (met != blob.label)):
            return False
    return True
