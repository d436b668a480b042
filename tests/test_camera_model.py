"""The simulated D435 ([camera] model = "d435"): its depth noise against Intel's formula, its holes
beside step edges, the ideal camera unchanged, seeded frames, a hole read as "no depth", and the
real cell's frames untouched by it."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.core.values import Observation
from adapters.pybullet import camera_model as cm
from policies.base import Grasp, tool_target
from tests.sim_support import sim_config

ROOT = Path(__file__).resolve().parent.parent


def world(model: str = "d435", objects: str = "ycb_l2", width: int = 640, height: int = 360, render: str = "roi"):
    from adapters.pybullet.world import PybulletWorld

    cfg = sim_config("rg6", objects, camera={"width": width, "height": height, "model": model, "render": render},
                     task={"num_objects": 1})
    w = PybulletWorld(cfg.world, cfg.context)
    w.open()
    return w


def floor_pixels(w, obs) -> tuple[slice, slice]:
    u0, v0, u1, v1 = obs.bin_region
    return slice(v0 + 10, v1 - 10), slice(u0 + 10, u1 - 10)


@pytest.mark.sim
def test_depth_noise_at_the_floor_has_the_rms_of_intels_formula_and_is_correlated():
    ideal, d435 = world("ideal"), world("d435")
    try:
        clean, noisy = ideal.capture(), d435.capture()   # an empty bin: the floor 1 m below the camera
    finally:
        ideal.close()
        d435.close()
    rows, cols = floor_pixels(d435, noisy)
    z, err = clean.depth[rows, cols], noisy.depth[rows, cols] - clean.depth[rows, cols]
    assert (noisy.depth[rows, cols] > 0).all()          # a flat textured floor: no holes
    expected = float(np.sqrt(np.mean(cm.depth_rms_m(z, 640) ** 2)))
    assert expected == pytest.approx(1.0 ** 2 * 0.08 / (320 / math.tan(math.radians(43.5)) * 0.05), rel=0.01)
    rms = float(np.sqrt(np.mean(err ** 2)))
    assert rms == pytest.approx(math.hypot(expected, 0.001 / math.sqrt(12)), rel=0.1)   # + the 1 mm units
    # spatially correlated: a pixel's error and its neighbour's agree (white noise would give ~0)
    assert np.corrcoef(err[:, :-1].ravel(), err[:, 1:].ravel())[0, 1] > 0.6


def test_the_occlusion_band_lies_left_of_a_step_with_the_baseline_width():
    fx, z_far, z_near = 924.0, 1.0, 0.8
    depth = np.full((4, 200), z_far, np.float32)
    depth[:, 100:150] = z_near                          # a box 20 cm high
    hidden = cm.occlusion_band(depth, fx)
    width = fx * cm.BASELINE_M * (1 / z_near - 1 / z_far)   # 11.6 px
    cols = np.nonzero(hidden[0])[0]
    assert cols.max() == 99 and len(cols) == pytest.approx(width, abs=1)   # beside the left edge only
    assert (hidden == hidden[0]).all()
    assert not cm.occlusion_band(np.full((4, 200), z_far, np.float32), fx).any()   # a flat floor: none


@pytest.mark.sim
def test_holes_appear_beside_a_box_on_the_side_the_right_imager_cannot_see():
    from adapters.pybullet.objects import resolve_set

    w = world("d435", width=1280, height=720)
    try:
        box = next(s for s in resolve_set("ycb_l2") if s.name == "cracker_box")
        w.place_object(box, (0.0, 0.0), 0.0)           # lies flat: a 6 cm step, edges along v
        obs = w.capture()
        clean = w.renderer.overhead(w.camera)[1]
    finally:
        w.close()
    rows, cols = floor_pixels(w, obs)
    on_box = clean < 0.99
    v = int(np.median(np.nonzero(on_box)[0]))
    us = np.nonzero(on_box[v])[0]
    left, right = us.min(), us.max()
    holes = np.nonzero(obs.depth[v] == 0)[0]
    expected = 924.0 * cm.BASELINE_M * (1 / clean[v, left + 5] - 1 / clean[v, left - 20])
    beside_left = holes[(holes < left) & (holes > left - 20)]
    assert len(beside_left) == pytest.approx(expected, abs=1.5)
    assert not ((holes > right) & (holes < right + 20)).any()
    floor = obs.depth[rows, cols][~on_box[rows, cols]]
    assert (floor == 0).mean() < 0.01                   # the flat floor away from the box keeps its depth


@pytest.mark.sim
def test_the_ideal_camera_gives_todays_render_exactly():
    import pybullet as p

    # the whole frame's render; the region-of-interest render against it: tests/test_render_roi.py
    w = world("ideal", objects="ycb_l1", render="full")
    try:
        w.new_scene(5)
        obs = w.capture()
        k = w.camera.intrinsics
        view, proj = w.renderer._overhead_matrices(w.camera)
        _, _, rgba, buf, _ = p.getCameraImage(k.width, k.height, view, proj, renderer=p.ER_TINY_RENDERER, shadow=0,
                                              flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=w.client)
    finally:
        w.close()
    rgb = np.asarray(rgba, np.uint8).reshape(k.height, k.width, 4)[:, :, :3]
    depth = (3.0 * 0.1 / (3.0 - 2.9 * np.asarray(buf, np.float32).reshape(k.height, k.width))).astype(np.float32)
    assert np.array_equal(obs.rgb, rgb) and np.array_equal(obs.depth, depth)
    assert w.sensor is None and "camera" not in w.truth()


@pytest.mark.sim
def test_the_same_scene_seed_gives_the_same_frames_and_another_seed_others():
    def frames(seed):
        w = world("d435", objects="ycb_l1+ycb_l2")
        try:
            w.new_scene(seed)
            shots = [w.capture(), w.capture()]
            return shots, w.truth()["camera"]
        finally:
            w.close()

    (a1, a2), rec_a = frames(11)
    (b1, b2), rec_b = frames(11)
    (c1, _), rec_c = frames(12)
    assert np.array_equal(a1.rgb, b1.rgb) and np.array_equal(a1.depth, b1.depth)
    assert np.array_equal(a2.rgb, b2.rgb) and np.array_equal(a2.depth, b2.depth)
    assert rec_a == rec_b and rec_a["seed"] == 11 and rec_a != rec_c
    assert not np.array_equal(a1.depth, a2.depth)       # each frame its own sensor noise
    assert not np.array_equal(a1.rgb, c1.rgb)


def test_a_hole_at_the_grasp_pixel_is_no_depth_not_far():
    cam = CameraModel(Intrinsics.d435().scaled(640, 360), overhead_pose(1.0))
    depth = np.full((360, 640), 1.0, np.float32)
    depth[150:210, 290:350] = 0.9                        # a box 10 cm high under the centre
    depth[175:185, 315:325] = 0.0                        # with a hole (a metal lid, say) at its centre
    obs = Observation(np.zeros((360, 640, 3), np.uint8), depth, cam)
    target = tool_target(Grasp(320, 180, 0.0), obs)
    assert target.z_m == pytest.approx(0.1, abs=1e-6)    # the box's top, not the floor
    nothing = Observation(obs.rgb, np.zeros_like(depth), cam)
    assert tool_target(Grasp(320, 180, 0.0), nothing).z_m == pytest.approx(0.0, abs=1e-6)


def test_the_real_cell_never_imports_the_simulated_camera():
    for path in sorted((ROOT / "adapters" / "real").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.startswith("adapters.pybullet") for n in names), f"{path.name} imports {names}"


def test_a_real_cell_frame_is_the_devices_own_whatever_the_camera_model(tmp_path):
    from adapters.real.world import RealWorld
    from adapters.real.ur5 import UR5Arm
    from tests import realsense_recording as rec
    from tests.rg6_server import RG6Box
    from tests.test_real_world import real_config
    from tests.ur_rtde_fake import FakeRobot

    recording = rec.record(tmp_path / "bin.db3")
    with RG6Box() as box:
        cfg = real_config(tmp_path, recording, box.port, camera={"model": "d435"})
        assert cfg.camera.model == "d435"
        robot = FakeRobot()
        w = RealWorld(cfg.world, cfg.context, arm=UR5Arm(cfg.world.arm, connect=robot.connect, clock=robot.clock,
                                                         sleep=robot.sleep))
        w.open()
        try:
            obs = w.capture()
        finally:
            w.close()
    assert np.array_equal(obs.rgb, rec.colour_image())   # not a level changed: no light, gain or noise
    seen = np.unique(obs.depth[obs.depth > 0])
    assert len(seen) <= 4                                 # the floor and the box top as recorded, no noise
    assert np.isclose(seen, rec.FLOOR_M, atol=1e-3).any() and np.isclose(seen, rec.FLOOR_M - rec.BOX_TOP_M, atol=1e-3).any()
