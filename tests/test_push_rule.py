"""The push rule (policies/push.py) on synthetic depth frames: a flat bin floor 1 m under an overhead
camera, balls and boxes of given sizes placed on it, the soft four-finger gripper mounted."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.core.profiles import PROFILES
from adapters.core.values import ObjectTruth, Observation
from policies.base import Push, push_target
from policies.config import PolicyConfig
from policies.push import GeometricPush, TruthPush, push_rule_for
from policies.truth import TruthPolicyConfig

W, H = 640, 360
CAM = CameraModel(Intrinsics.d435().scaled(W, H), overhead_pose(1.0))
PX = CAM.metres_to_pixels(1.0, 1.0)                      # pixels per metre at the floor
U0, V0 = 181, 19                                          # a 0.60 x 0.70 m bin floor
REGION = (U0, V0, U0 + int(0.60 * PX), V0 + int(0.70 * PX))
SPAN = CAM.metres_to_pixels(0.234, 1.0)                   # omni4's open span with the wall clearance
BALL = 0.033
YS, XS = np.mgrid[0:H, 0:W]


def floor() -> np.ndarray:
    return np.ones((H, W), np.float32)


def ball(depth, u, v, r=BALL):
    d2 = ((XS - u) ** 2 + (YS - v) ** 2) / PX ** 2
    inside = d2 < r * r
    depth[inside] = np.minimum(depth[inside], 1.0 - (r + np.sqrt(r * r - d2[inside])))


def box(depth, u, v, half_u, half_v, height, angle=0.0):
    a = (XS - u) * math.cos(angle) + (YS - v) * math.sin(angle)
    b = -(XS - u) * math.sin(angle) + (YS - v) * math.cos(angle)
    inside = (np.abs(a) <= half_u * PX) & (np.abs(b) <= half_v * PX)
    depth[inside] = np.minimum(depth[inside], 1.0 - height)


def observe(depth, scene=None) -> Observation:
    return Observation(np.zeros((H, W, 3), np.uint8), depth, CAM, REGION, open_span_px=SPAN,
                       gripper=PROFILES["omni4"], scene=scene, true_depth=depth if scene is not None else None)


RULE = GeometricPush(PolicyConfig(type="heuristic"))
PLAIN = GeometricPush(PolicyConfig(type="heuristic"), kinds=("plain",))   # straight pushes from beside only


def direction(push: Push) -> np.ndarray:
    return np.array([math.cos(push.angle), math.sin(push.angle)])


def end(push: Push) -> np.ndarray:
    return np.array([push.u, push.v]) + push.length_m * PX * direction(push)


def inside(point) -> bool:
    u0, v0, u1, v1 = REGION
    return u0 <= point[0] <= u1 and v0 <= point[1] <= v1


def start_clear(push: Push, depth: np.ndarray, radius_m: float = 0.02) -> bool:
    """Nothing above the push height within `radius_m` of the start, and depth nearly everywhere there
    (the rule lets 2 % of a footprint be the sensor's scattered holes)."""
    near = (XS - push.u) ** 2 + (YS - push.v) ** 2 <= (radius_m * PX) ** 2
    seen = depth[near]
    return bool(np.mean(seen <= 0) <= 0.02 and np.all(1.0 - seen[seen > 0] <= push.height_m))


def on_object(push: Push, depth: np.ndarray) -> bool:
    """The press starts on something standing well above the floor (the object's top)."""
    return 1.0 - float(depth[int(round(push.v)), int(round(push.u))]) > 0.02


def test_a_ball_pressed_into_a_corner_gets_a_press_and_drag_away_from_both_walls():
    # 4 mm from both walls: no fingertip fits between it and either wall
    u, v = U0 + (BALL + 0.004) * PX, V0 + (BALL + 0.004) * PX
    depth = floor()
    ball(depth, u, v)
    push = RULE.choose(observe(depth))
    assert push is not None and push.press and push.reason == "corner"
    d = direction(push)
    assert d[0] > 0.3 and d[1] > 0.3                        # away from the left and the top wall
    assert math.hypot(push.u - u, push.v - v) < 0.01 * PX and on_object(push, depth)   # on its top
    assert 0.05 <= push.length_m <= 0.15 and inside(end(push))
    target = push_target(push, observe(depth))
    assert target.press and target.z_m == pytest.approx(push.height_m, abs=1e-6)


def test_a_ball_against_one_wall_with_room_gets_no_press():
    depth = floor()
    ball(depth, U0 + BALL * PX + 1, 180)
    assert RULE.choose(observe(depth)) is None


def test_no_press_where_a_taller_object_stands_in_the_drag_path():
    u, v = U0 + (BALL + 0.004) * PX, V0 + (BALL + 0.004) * PX
    depth = floor()
    ball(depth, u, v)
    box(depth, u + 0.10 * PX, v + 0.10 * PX, 0.03, 0.03, 0.08)   # on the diagonal out of the corner
    push = RULE.choose(observe(depth))
    if push is not None and push.press:
        d = direction(push)
        assert not (d[0] > 0.6 and d[1] > 0.6)               # not straight at the box


def test_a_ball_in_a_corner_is_pushed_out_of_it_from_a_clear_start():
    # 1 cm from the left wall, 3 cm from the top: no closing direction lands both open fingers in the bin
    u, v = U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX
    depth = floor()
    ball(depth, u, v)
    push = PLAIN.choose(observe(depth))
    assert push is not None and push.reason == "corner"
    assert inside((push.u, push.v)) and inside(end(push)) and start_clear(push, depth)
    # the fingertips start on the top wall's side of the ball, so the contact drives it away from that
    # wall: out of the corner (it cannot be driven from both walls at once: no fingertip fits between)
    assert push.v < v and direction(push)[1] > 0


def test_with_room_on_the_corner_side_the_push_drives_it_away_from_both_walls_or_along_one():
    u, v = U0 + (BALL + 0.005) * PX, V0 + (BALL + 0.08) * PX
    depth = floor()
    ball(depth, u, v)
    push = PLAIN.choose(observe(depth))
    assert push is not None and push.reason == "corner"
    d = direction(push)
    assert d[1] > 0.9                       # away from the top wall, at most a little toward the left one
    assert start_clear(push, depth) and inside(end(push))


def test_a_long_box_against_one_wall_gets_a_push_away_from_it():
    # 4 x 18 cm lying along the left wall, 1 cm from it: across it the fingers hit the wall, along it
    # it is longer than the 150 mm stroke
    depth = floor()
    box(depth, U0 + 0.03 * PX, 180, 0.02, 0.09, 0.04)
    push = PLAIN.choose(observe(depth))
    assert push is not None and push.reason == "wall"
    assert start_clear(push, depth) and inside(end(push))
    # where it starts the fingertips meet the box's end beside its centre line, on the open side
    assert push.u >= U0 + 0.02 * PX


def test_an_object_in_the_middle_with_room_around_needs_no_push():
    depth = floor()
    ball(depth, 320, 180)
    assert RULE.choose(observe(depth)) is None


def test_a_ball_against_one_wall_needs_no_push_the_fingers_close_along_the_wall():
    depth = floor()
    ball(depth, U0 + BALL * PX + 1, 180)
    assert RULE.choose(observe(depth)) is None


def test_a_box_wider_than_the_stroke_gets_a_push_only_when_asked_for():
    depth = floor()
    box(depth, 320, 180, 0.079, 0.105, 0.07)       # the cracker box lying flat: 158 mm > 150 mm
    assert RULE.choose(observe(depth)) is None     # a push cannot make it fit (push_too_wide's reasons)
    push = GeometricPush(PolicyConfig(type="heuristic", push_too_wide=True)).choose(observe(depth))
    assert push is not None and push.reason == "too_wide"
    assert start_clear(push, depth) and inside(end(push))


def test_no_push_starts_inside_another_object():
    # a corner ball with a tall box where the best start was (beside it on the top wall's side)
    u, v = U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX
    depth = floor()
    ball(depth, u, v)
    first = PLAIN.choose(observe(depth))
    box(depth, first.u, first.v, 0.02, 0.02, 0.1)
    push = PLAIN.choose(observe(depth))
    if push is not None:
        assert start_clear(push, depth)
        assert math.hypot(push.u - first.u, push.v - first.v) > 0.02 * PX


def test_holes_are_neither_objects_nor_clear_floor():
    depth = floor()
    depth[100:160, 300:360] = 0.0                     # a patch without depth in the open
    assert PLAIN.choose(observe(depth)) is None        # no object made of it
    u, v = U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX
    ball(depth, u, v)
    first = PLAIN.choose(observe(depth))
    assert first is not None
    depth[int(first.v) - 12:int(first.v) + 13, int(first.u) - 12:int(first.u) + 13] = 0.0
    push = PLAIN.choose(observe(depth))
    assert push is None or start_clear(push, depth)


def test_a_push_that_would_leave_the_bin_is_shortened_never_ends_outside():
    depth = floor()
    u, v = U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX
    ball(depth, u, v)
    push = PLAIN.choose(observe(depth))
    assert push.length_m <= 0.10 + 1e-9 and inside(end(push))


def test_the_push_target_is_on_the_table_at_the_push_height():
    depth = floor()
    ball(depth, U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX)
    obs = observe(depth)
    push = PLAIN.choose(obs)
    target = push_target(push, obs)
    assert target.z_m == pytest.approx(push.height_m, abs=1e-6)
    assert target.length_m == push.length_m


def test_truth_pushes_from_the_scene_footprints():
    depth = floor()
    u, v = U0 + (BALL + 0.01) * PX, V0 + (BALL + 0.03) * PX
    ball(depth, u, v)
    scene = (ObjectTruth("tennis_ball", u, v, 0.0, 2 * BALL, 2 * BALL, 2 * BALL, 1.0, 3000),)
    rule = push_rule_for(TruthPolicyConfig())
    assert isinstance(rule, TruthPush) and rule.needs_scene_truth
    push = rule.choose(observe(depth, scene))
    assert push is not None and push.object == "tennis_ball" and push.reason == "corner"
    assert push.press and on_object(push, depth) and inside(end(push))
    plain = TruthPush(TruthPolicyConfig(), kinds=("plain",)).choose(observe(depth, scene))
    assert plain is not None and not plain.press and start_clear(plain, depth) and inside(end(plain))


def test_push_rule_for_picks_the_depth_rule_for_other_policies():
    rule = push_rule_for(PolicyConfig(type="heuristic"))
    assert type(rule) is GeometricPush and not rule.needs_scene_truth


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.booleans()), min_size=1, max_size=4),
       st.floats(0.0, 0.2))
def test_every_push_starts_and_ends_inside_the_bin_on_clear_floor(objects, holes):
    rng = np.random.default_rng(len(objects))
    depth = floor()
    for fu, fv, is_ball in objects:
        u = REGION[0] + 5 + fu * (REGION[2] - REGION[0] - 10)
        v = REGION[1] + 5 + fv * (REGION[3] - REGION[1] - 10)
        if is_ball:
            ball(depth, u, v)
        else:
            box(depth, u, v, 0.02 + 0.06 * fu, 0.03 + 0.06 * fv, 0.05, angle=fu * fv * 3)
    depth[rng.random((H, W)) < holes * 0.05] = 0.0      # scattered holes
    depth += rng.normal(0, 0.002, (H, W)).astype(np.float32) * (depth > 0)   # a few mm of noise
    push = RULE.choose(observe(depth))
    if push is not None:
        assert inside((push.u, push.v)) and inside(end(push))
        if push.press:                                   # on the object it drags, never on the floor
            assert on_object(push, depth) and push.reason in ("corner", "wall")
        else:
            assert start_clear(push, depth, radius_m=0.015)
