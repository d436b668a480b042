"""`[policy] fit_check` (policies.depth_lines.fits_between_fingers) on synthetic depth frames: what stands
under a grasp's centre must fit between the open fingers along its closing line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adapters.core.profiles import PROFILES
from adapters.core.values import Observation
from policies.base import Grasp
from policies.depth_lines import fits_between_fingers
from policies.fcn.config import FcnPolicyConfig
from policies.fcn.policy import fitting
from tests.test_push_rule import CAM, H, PX, REGION, SPAN, W, ball, box, floor

MARGIN, INSERTION = 0.01, 0.05


def observe(depth, gripper="omni4") -> Observation:
    return Observation(np.zeros((H, W, 3), np.uint8), depth, CAM, REGION, open_span_px=SPAN,
                       gripper=PROFILES[gripper] if gripper else None)


def fits(depth, u, v, angle, gripper="omni4") -> bool:
    return bool(fits_between_fingers(observe(depth, gripper), np.array([u]), np.array([v]), np.array([angle]),
                                     MARGIN, INSERTION)[0])


def test_a_flat_cracker_box_does_not_fit_across_either_side_and_a_ball_does():
    depth = floor()
    box(depth, 300, 180, 0.079, 0.105, 0.060)           # the cracker box lying flat: 158 x 210 mm
    assert not fits(depth, 300, 180, 0.0) and not fits(depth, 300, 180, math.pi / 2)
    depth = floor()
    ball(depth, 300, 180, 0.048)                          # the softball, 96 mm
    assert all(fits(depth, 300, 180, a) for a in np.linspace(0, math.pi, 7, endpoint=False))


def test_a_box_fits_across_its_narrow_side_only_when_that_side_is_under_the_stroke():
    depth = floor()
    box(depth, 300, 180, 0.0445, 0.0875, 0.038)         # the sugar box lying: 89 x 175 mm
    assert fits(depth, 300, 180, 0.0)                     # across 89 mm
    assert not fits(depth, 300, 180, math.pi / 2)         # along 175 mm


def test_two_objects_touching_along_the_closing_line_do_not_fit_where_each_alone_does():
    d = 0.07 * PX
    depth = floor()
    box(depth, 300, 180, 0.035, 0.03, 0.06)
    box(depth, 300 + d, 180, 0.035, 0.03, 0.06)          # 140 mm together along u
    assert not fits(depth, 300, 180, 0.0)
    assert fits(depth, 300, 180, math.pi / 2)             # across them: 60 mm
    alone = floor()
    box(alone, 300, 180, 0.035, 0.03, 0.06)
    assert fits(alone, 300, 180, 0.0)


def test_a_lower_neighbour_under_where_the_fingertips_go_does_not_block():
    depth = floor()
    box(depth, 300, 180, 0.03, 0.03, 0.10)               # a tall can-like box: tips go 50 mm under its top
    box(depth, 300 + 0.06 * PX, 180, 0.04, 0.04, 0.03)   # a 30 mm-high one touching it, under the tips
    assert fits(depth, 300, 180, 0.0)


def test_holes_end_the_run_and_unknown_frames_pass_everything():
    depth = floor()
    box(depth, 300, 180, 0.079, 0.105, 0.060)
    assert fits(depth, 300, 180, 0.0, gripper=None)       # no fingers named: nothing to judge by
    no_depth = Observation(np.zeros((H, W, 3), np.uint8), None, CAM, REGION, gripper=PROFILES["omni4"])
    assert fits_between_fingers(no_depth, np.array([300.0]), np.array([180.0]), np.array([0.0]), MARGIN, INSERTION)[0]
    holed = depth.copy()
    holed[:, 300 + int(0.03 * PX):300 + int(0.03 * PX) + 4] = 0.0   # an occlusion band across the box
    assert fits(holed, 300, 180, 0.0)                     # the run ends at the hole: 79 + 30 mm, under 130
    centre_hole = depth.copy()
    centre_hole[175:186, 295:306] = 0.0
    assert fits(centre_hole, 300, 180, 0.0)               # no depth at the centre: not judged


@settings(max_examples=60, deadline=None)
@given(width_mm=st.integers(40, 200), angle=st.floats(0, math.pi, exclude_max=True))
def test_a_box_fits_across_exactly_when_its_side_plus_the_margins_is_under_the_stroke(width_mm, angle):
    """A box seen across its `width_mm` side at any image angle: it fits when width + 2 margins is
    under omni4's 150 mm stroke, give or take the sampling step and a pixel's rounding (about 4 mm)."""
    depth = floor()
    box(depth, 320, 180, width_mm / 2000, 0.02, 0.06, angle=angle)
    got = fits(depth, 320, 180, angle)
    room_mm = (0.150 - 2 * MARGIN) * 1000
    if abs(width_mm - room_mm) > 6:
        assert got == (width_mm < room_mm), (width_mm, got)


def test_the_policy_drops_only_what_does_not_fit_and_keeps_the_order():
    depth = floor()
    box(depth, 200, 180, 0.079, 0.105, 0.060)
    ball(depth, 420, 180, 0.0375)
    grasps = [Grasp(200, 180, 0.0, 0.9), Grasp(420, 180, 0.0, 0.8), Grasp(200, 180, 1.5, 0.7), Grasp(420, 180, 1.0, 0.6)]
    cfg = FcnPolicyConfig(fit_check=True)
    assert fitting(grasps, observe(depth), cfg) == [grasps[1], grasps[3]]
    assert fitting([], observe(depth), cfg) == []


@pytest.mark.parametrize("value", ["yes", -0.1, 0.2])
def test_bad_fit_settings_are_refused(value):
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        FcnPolicyConfig(fit_check=value) if value == "yes" else FcnPolicyConfig(fit_margin_m=value)
