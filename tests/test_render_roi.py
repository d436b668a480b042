"""`[camera] render = "roi"` (adapters/pybullet/roi.py): inside the region of interest (the bin floor
and half a crop around it) the frame is the full render's — for the ideal camera within 1 grey level
and 1 mm, for the D435 the same draws on the same pixels — outside it the empty cell's view; a crop
at the bin wall is the same; a cycle collects the same labels and crops."""

from __future__ import annotations

import numpy as np
import pytest

from controller.config.compose import ConfigError, build_config
from controller.listeners.recorder import crop_around, crop_side
from tests.sim_support import sim_config

pytestmark = pytest.mark.sim

OBJECTS = "ycb_l1+ycb_l2"


def world(render: str, model: str = "ideal", seed: int | None = 3, num_objects: int = 16):
    from adapters.pybullet.world import PybulletWorld

    cfg = sim_config("rg6", OBJECTS, camera={"width": 1280, "height": 720, "model": model, "render": render},
                     task={"num_objects": num_objects})
    w = PybulletWorld(cfg.world, cfg.context)
    w.open()
    if seed is not None:
        w.new_scene(seed)
    return w


def frames(render: str, model: str = "ideal", captures: int = 1):
    w = world(render, model)
    try:
        shots = [w.capture() for _ in range(captures)]
        return w.poses(), shots, w.true_depth(), w.window, w.bin_region()
    finally:
        w.close()


def region_of_interest(region, side: int, shape) -> tuple[slice, slice]:
    """The pixels a policy or a crop can see: the bin region and half a crop around it."""
    u0, v0, u1, v1 = region
    h = side // 2
    return slice(max(0, v0 - h), min(shape[0], v1 + h)), slice(max(0, u0 - h), min(shape[1], u1 + h))


def test_the_ideal_roi_frame_is_the_full_frame_inside_the_region_and_the_empty_cell_outside():
    poses_roi, (roi,), true_roi, window, region = frames("roi")
    poses_full, (full,), _, _, _ = frames("full")
    assert poses_roi == poses_full            # the same pile: rendering never touches the physics
    assert window is not None and window != (0, 0, 1280, 720)
    rows, cols = region_of_interest(region, crop_side(1280), roi.rgb.shape)
    drgb = np.abs(roi.rgb[rows, cols].astype(int) - full.rgb[rows, cols].astype(int))
    assert drgb.max() <= 1
    assert np.abs(roi.depth[rows, cols] - full.depth[rows, cols]).max() <= 1e-3
    assert np.array_equal(true_roi, roi.depth)
    # outside the rendered window: what the camera sees of the cell without objects
    empty = world("full", seed=None)
    try:
        bare = empty.capture()
    finally:
        empty.close()
    outside = np.ones(roi.depth.shape, bool)
    u0, v0, u1, v1 = window
    outside[v0:v1, u0:u1] = False
    assert outside.any()
    assert np.array_equal(roi.rgb[outside], bare.rgb[outside]) and np.array_equal(roi.depth[outside], bare.depth[outside])


def test_a_crop_at_the_bin_wall_is_the_same_with_both_renders():
    _, (roi,), _, _, region = frames("roi")
    _, (full,), _, _, _ = frames("full")
    side = crop_side(1280)
    u0, v0, u1, v1 = region
    for u, v in ((u0, v0), (u1 - 1, v1 - 1), (u0, (v0 + v1) / 2), (u1 - 1, v0)):   # the corners, a wall's middle
        a, b = crop_around(roi.rgb, u, v, side), crop_around(full.rgb, u, v, side)
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1, (u, v)


def test_the_d435_roi_frame_has_the_full_frames_draws_inside_the_region():
    _, shots_roi, true_roi, _, region = frames("roi", "d435", captures=2)
    _, shots_full, true_full, _, _ = frames("full", "d435", captures=2)
    rows, cols = region_of_interest(region, crop_side(1280), shots_roi[0].rgb.shape)
    for roi, full in zip(shots_roi, shots_full):
        drgb = np.abs(roi.rgb[rows, cols].astype(int) - full.rgb[rows, cols].astype(int)).max(axis=2)
        ddepth = np.abs(roi.depth[rows, cols] - full.depth[rows, cols])
        # the same light, noise crops and coarse depth-noise field: the same frame bar a rare pixel
        # whose render or rounding falls the other side of a step
        assert (drgb > 1).mean() < 1e-3 and (ddepth > 1.01e-3).mean() < 1e-3
        # and statistically alike: the depth error and the holes, the colour's level
        err_roi = (roi.depth - true_roi)[rows, cols][roi.depth[rows, cols] > 0]
        err_full = (full.depth - true_full)[rows, cols][full.depth[rows, cols] > 0]
        assert err_roi.std() == pytest.approx(err_full.std(), rel=0.02)
        assert (roi.depth[rows, cols] == 0).mean() == pytest.approx((full.depth[rows, cols] == 0).mean(), abs=1e-3)
        assert roi.rgb[rows, cols].mean() == pytest.approx(full.rgb[rows, cols].mean(), abs=0.1)
    assert not np.array_equal(shots_roi[0].rgb, shots_roi[1].rgb)   # each frame its own draws


def test_a_margin_under_half_a_crop_is_refused():
    with pytest.raises(ConfigError, match="roi_margin_px"):
        build_config({"camera": {"roi_margin_px": 60}, "collect": {"crop_px": 160}}, "<test>")
    build_config({"camera": {"roi_margin_px": 60, "render": "full"}, "collect": {"crop_px": 160}}, "<test>")


def test_a_collecting_cycle_gets_the_same_labels_and_crops_with_both_renders():
    from benchmarks.support import collection_cycle, drive
    from controller.cycle.commands import CommandQueue
    from controller.listeners.recorder import DatasetRecorder
    from policies.dataset.format import decode_crop

    def rows(render: str) -> list[dict]:
        out: list[dict] = []
        cfg = sim_config("rg6", "toys", "random", camera={"width": 640, "height": 360, "model": "ideal", "render": render},
                         task={"num_objects": 8, "attempts": 6, "place": "back"}, cycle=collection_cycle(6),
                         cell={"seed": 2})
        drive(cfg, listeners=[DatasetRecorder(lambda row, obs: out.append(row) or True, CommandQueue(), 160)])
        return out

    roi, full = rows("roi"), rows("full")
    assert len(roi) == len(full) == 6
    for a, b in zip(roi, full):
        assert (a["u"], a["v"], a["angle"], a["label"], a["outcome"]) == (b["u"], b["v"], b["angle"], b["label"], b["outcome"])
        assert np.abs(decode_crop(a["crop_png"]).astype(int) - decode_crop(b["crop_png"]).astype(int)).max() <= 1


def test_the_ground_truth_segmentation_is_the_full_renders():
    # seed 3's pile has a box over the left wall, past the window: the whole frame is rendered then
    w = world("roi", seed=None)
    try:
        for seed in (3, 4):
            w.new_scene(seed)
            assert np.array_equal(w.segmentation(), w.renderer.segmentation(w.camera))
    finally:
        w.close()
