"""The scripted world's push: its script cycles, a `moved` push changes the next frame along the pushed
corridor (where a before/after comparison looks) and nowhere far from it, `no_move` and `collision`
change nothing, faults happen in the push call, and the close before a push holds nothing."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pydantic import ValidationError

from adapters.base import Pusher
from adapters.core.config import CameraConfig, CellContext
from adapters.core.values import PushTarget, ToolTarget
from adapters.scripted import ScriptedFault, ScriptedGripper, ScriptedWorld, ScriptedWorldConfig
from adapters.gripper_config import GripperConfig

CONTEXT = CellContext(seed=0, camera=CameraConfig(), objects="ycb_l1", num_objects=3)


def world_with(**cfg) -> ScriptedWorld:
    world = ScriptedWorld(ScriptedWorldConfig(**cfg), CONTEXT)
    world.new_scene(0)
    return world


def corridor(obs, target: PushTarget, margin_px: float = 1.0) -> np.ndarray:
    """The pixels a runner compares: within the rectangle swept from the push's start pixel along its
    direction for its length, `margin_px` wider on each side and at each end."""
    cam = obs.camera
    u0, v0, _ = cam.table_to_pixel(target.x_m, target.y_m, 0.0)
    u1, v1, _ = cam.table_to_pixel(*target.end, 0.0)
    length = math.hypot(u1 - u0, v1 - v0)
    du, dv = (u1 - u0) / length, (v1 - v0) / length
    v, u = np.mgrid[0:obs.height, 0:obs.width].astype(float)
    along = (u - u0) * du + (v - v0) * dv
    across = -(u - u0) * dv + (v - v0) * du
    return (along >= -margin_px) & (along <= length + margin_px) & (np.abs(across) <= margin_px + 1.0)


def changed(before, after, threshold: float = 30.0) -> np.ndarray:
    """Pixels whose grey level differs by more than `threshold` (the frames have no depth)."""
    assert before.depth is None and after.depth is None
    grey = [o.rgb.astype(float).mean(axis=2) for o in (before, after)]
    return np.abs(grey[1] - grey[0]) > threshold


def test_the_scripted_world_is_a_pusher():
    assert issubclass(ScriptedWorld, Pusher)


def test_the_push_script_cycles_and_reports_its_durations():
    world = world_with(push_script=["moved", "no_move", "collision"], push_s=4.5)
    target = PushTarget(0.0, 0.0, 0.02, 0.0, 0.10)
    motions = [world.push(target) for _ in range(4)]
    assert [m.collided for m in motions] == [False, False, True, False]
    assert all(m.duration_s == 4.5 for m in motions)
    assert world.truth()["push"] == "moved"
    world.capture()
    world.approach(ToolTarget(0.0, 0.0, 0.0, 0.0))
    assert "push" not in world.truth()                   # a grasp attempt's truth after the push's


@pytest.mark.parametrize("yaw", [0.0, 0.7, math.pi, 4.0])
def test_a_moved_push_changes_the_next_frame_along_its_corridor_and_a_no_move_does_not(yaw):
    world = world_with(push_script=["moved", "no_move", "collision", "moved"])
    target = PushTarget(0.05, -0.08, 0.02, yaw, 0.10)
    before = world.capture()
    kept = before.rgb.copy()
    world.push(target)
    after = world.capture()
    mask = corridor(before, target)
    diff = changed(before, after)
    assert diff[mask].all()                              # the whole corridor changed
    far = ~corridor(before, target, margin_px=12.0)
    assert not diff[far].any()                           # and nothing far from it
    assert np.array_equal(before.rgb, kept)              # the frame handed out before is kept as it was
    for _ in ("no_move", "collision"):
        prior = world.capture()
        world.push(target)
        assert not changed(prior, world.capture()).any()
    prior = world.capture()
    world.push(target)                                   # a second `moved` along the same corridor changes it again
    assert changed(prior, world.capture())[mask].all()


def test_push_faults_happen_in_the_push_call():
    world = world_with(push_script=["error", "timeout:push", "no_move"], hang_s=0.05)
    target = PushTarget(0.0, 0.0, 0.02, 0.0, 0.10)
    with pytest.raises(ScriptedFault, match="push"):
        world.push(target)
    start = time.monotonic()
    world.push(target)
    assert time.monotonic() - start >= 0.05
    assert not world.push(target).collided


@pytest.mark.parametrize("bad", [[], ["pushed"], ["moved:push"], ["error:close"], ["success"]])
def test_a_wrong_push_script_is_refused(bad):
    with pytest.raises(ValidationError, match="push_script"):
        ScriptedWorldConfig(push_script=bad)


def test_the_close_before_a_push_holds_nothing_and_meets_no_close_fault():
    world = world_with(script=["error:close"])
    gripper = ScriptedGripper(GripperConfig(type="omni4"), world, "omni4")
    world.mount(gripper)
    world.capture()
    grip = gripper.grip(30.0)                          # at home: no approach since the frame
    assert not grip.has_object and gripper.width() == gripper.profile.min_width_m
    world.push(PushTarget(0.0, 0.0, 0.02, 0.0, 0.10))
    gripper.release()
    world.home()
    world.approach(ToolTarget(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ScriptedFault, match="close"):   # the grasp's close still meets it
        gripper.grip(30.0)


def test_a_press_push_is_scripted_like_any_other():
    world = world_with(push_script=["moved", "collision"])
    plain, press = PushTarget(0.05, -0.08, 0.008, 0.7, 0.10), PushTarget(0.05, -0.08, 0.008, 0.7, 0.10, press=True)
    before = world.capture()
    assert not world.push(press).collided
    assert world.truth()["push"] == "moved"
    assert changed(before, world.capture())[corridor(before, plain)].all()   # the same corridor as a plain push
    assert world.push(press).collided
