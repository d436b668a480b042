"""`[policy] centre_grasps` (policies.depth_lines.centred_on_object) on synthetic depth frames: a
grasp moves to the middle of the object under it, along the jaws and across them."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from adapters.core.profiles import PROFILES
from adapters.core.values import Observation
from policies.base import Grasp
from policies.depth_lines import CENTRE_STEP_PX, MAX_RUN_M, centred_on_object
from policies.fcn.config import FcnPolicyConfig
from policies.fcn.policy import fitting
from tests.test_push_rule import CAM, H, PX, REGION, SPAN, W, ball, box, floor

INSERTION = 0.05


def observe(depth) -> Observation:
    return Observation(np.zeros((H, W, 3), np.uint8), depth, CAM, REGION, open_span_px=SPAN,
                       gripper=PROFILES["omni4"])


def centred(depth, u, v, angle) -> tuple[float, float]:
    cu, cv = centred_on_object(observe(depth), np.array([u]), np.array([v]), np.array([angle]), INSERTION)
    return float(cu[0]), float(cv[0])


#: how far from the middle a centred grasp may end along each line: half the sampling step (a run's
#: end is found at the first sample past it, so each end reads up to one step long and their mean
#: half a step) plus half a pixel (each sample reads the pixel its point rounds to)
CENTRING_RESOLUTION_PX = CENTRE_STEP_PX / 2 + 0.5


@settings(max_examples=50, deadline=None)
@given(along_mm=st.integers(-70, 70), across_mm=st.integers(-30, 30), angle=st.floats(0, math.pi, exclude_max=True))
def test_a_grasp_anywhere_on_a_lying_sugar_box_moves_to_its_centre(along_mm, across_mm, angle):
    """The sugar box lying (89 x 175 mm), long side along `angle + 90 deg`, grasped across its narrow
    side `along_mm` from the centre along it and `across_mm` across: the grasp ends at the centre
    within the rule's resolution along the jaws and across them (2 px each: 4.3 mm). A bound on the
    distance alone (4 mm) was tighter than the 3 px steps allow: 0.9% of uniform draws passed it."""
    depth = floor()
    box(depth, 320, 180, 0.0445, 0.0875, 0.038, angle=angle)
    jaw = np.array([-math.sin(angle), math.cos(angle)])
    close = np.array([math.cos(angle), math.sin(angle)])
    start = np.array([320.0, 180.0]) + (along_mm * jaw + across_mm * close) * PX / 1000
    u, v = centred(depth, *start, angle)
    off = np.array([u - 320, v - 180])
    assert abs(off @ jaw) <= CENTRING_RESOLUTION_PX and abs(off @ close) <= CENTRING_RESOLUTION_PX, (u, v)


def test_a_ball_grasped_off_centre_is_taken_at_its_centre():
    depth = floor()
    ball(depth, 300, 180, 0.048)
    u, v = centred(depth, 300 + 0.02 * PX, 180 - 0.015 * PX, 0.3)
    assert math.hypot(u - 300, v - 180) <= 0.006 * PX


def test_a_taller_neighbour_touching_end_to_end_ends_the_run_at_the_step():
    """Two boxes end to end along the jaws, 40 mm and 80 mm high: the grasp on the low one stays on it."""
    depth = floor()
    box(depth, 300, 180, 0.03, 0.06, 0.04)                       # 60 x 120 mm, 40 mm high
    box(depth, 300, 180 + 0.10 * PX, 0.03, 0.04, 0.08)           # touching it along v, 80 mm high
    u, v = centred(depth, 300, 180 + 0.03 * PX, 0.0)
    assert abs(u - 300) <= 2 and abs(v - 180) <= 0.004 * PX


def test_what_runs_past_the_longest_object_or_has_no_depth_is_left_where_it_is():
    depth = floor()
    box(depth, 320, 180, 0.03, 0.5 * MAX_RUN_M + 0.02, 0.04)    # a 34 cm bar: a pile, not an object
    u, v = centred(depth, 320 + 0.01 * PX, 180 + 0.05 * PX, 0.0)
    assert abs(v - (180 + 0.05 * PX)) < 1e-6 and abs(u - 320) <= 2   # across it, it is still centred
    hole = floor()
    box(hole, 320, 180, 0.03, 0.08, 0.04)
    hole[170:191, 310:331] = 0.0
    assert centred(hole, 320, 180, 0.0) == (320.0, 180.0)
    no_depth = Observation(np.zeros((H, W, 3), np.uint8), None, CAM, REGION, gripper=PROFILES["omni4"])
    assert centred_on_object(no_depth, np.array([5.0]), np.array([6.0]), np.array([0.0]), INSERTION) == (5.0, 6.0)


def test_the_policy_centres_keeps_scores_and_order_and_then_checks_the_fit():
    depth = floor()
    box(depth, 250, 180, 0.0445, 0.0875, 0.038)                  # sugar box, long along v
    box(depth, 430, 180, 0.079, 0.105, 0.060)                    # the flat cracker box: never fits
    grasps = [Grasp(250, 180 + 0.05 * PX, 0.0, 0.9), Grasp(430, 200, 0.0, 0.8), Grasp(250, 170, 0.0, 0.7)]
    out = fitting(grasps, observe(depth), FcnPolicyConfig(fit_check=True, centre_grasps=True))
    assert [g.score for g in out] == [0.9, 0.7]
    assert all(abs(g.u - 250) <= 2 and abs(g.v - 180) <= 0.004 * PX for g in out)
    assert fitting(grasps, observe(depth), FcnPolicyConfig()) == grasps   # both off: untouched



def test_a_centred_grasp_whose_open_fingers_would_land_outside_the_bin_is_dropped():
    edge = floor()
    box(edge, REGION[0] + 0.10 * PX, 180, 0.04, 0.04, 0.04)       # 6 cm from the bin's left edge
    near = Grasp(REGION[0] + 0.13 * PX, 180, 0.0, 0.9)            # on it, 3 cm off: the open fingers fit here, not at its centre
    assert fitting([near], observe(edge), FcnPolicyConfig(centre_grasps=True, inside_bin=False))
    assert fitting([near], observe(edge), FcnPolicyConfig(centre_grasps=True)) == []
