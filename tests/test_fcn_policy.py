"""The `fcn` and `sampling_cnn` policies on a frame: where their grasps are, how many, how ranked."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from adapters.core.values import Observation
from adapters.core.camera import CameraModel, Intrinsics
from controller.config import registry
from policies import angles
from policies.fcn.checkpoint import make_sidecar, save_model
from policies.fcn.network import build
from tests.conftest import scripted_config

BIN = (300, 100, 1000, 600)


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    torch.manual_seed(0)
    net = build("fast").eval()
    return save_model(net, tmp_path_factory.mktemp("m") / "fast", make_sidecar(net, crop_px=160, seed=0))


@pytest.fixture
def frame():
    rgb = np.random.default_rng(0).integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    return Observation(rgb, None, CameraModel(Intrinsics.d435()), BIN)


def make(kind, model, **extra):
    cfg = scripted_config(policy={"type": kind, "model": str(model), "threads": 1, **extra})
    policy = registry.policies.entry(kind).factory_for(None)(cfg.policy, cfg.context)
    policy.load()
    return policy


def test_fcn_ranks_a_stride_8_grid_over_the_bin(model, frame):
    policy = make("fcn", model, max_grasps=100_000)
    probs, us, vs = policy.success_map(frame)
    assert probs.shape[0] == angles.N_BINS and np.all((probs >= 0) & (probs <= 1))
    # `fast`: stride 4 network px at half scale = 8 frame px
    assert np.allclose(np.diff(us), 8, atol=0.6) and np.allclose(np.diff(vs), 8, atol=0.6)
    # the first cell is the crop whose centre is the bin's corner (half a pixel: even crop side)
    assert abs(us[0] - BIN[0]) <= 1 and abs(vs[0] - BIN[1]) <= 1
    grasps = policy.rank(frame)
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    assert all(BIN[0] <= g.u <= BIN[2] - 1 and BIN[1] <= g.v <= BIN[3] - 1 for g in grasps)
    assert {angles.angle_to_bin(g.angle) for g in grasps} == set(range(18))
    assert all(np.isclose(g.angle, angles.bin_to_angle(angles.angle_to_bin(g.angle))) for g in grasps)
    cells = len({(round(g.u), round(g.v)) for g in grasps})
    # a 700 x 500 bin at 8 px: 88 x 63 cells, all 18 angles of each (99,792 <= max_grasps)
    assert len(grasps) == cells * 18 and 86 * 61 <= cells <= 89 * 64
    assert max(scores) <= float(probs.max())


def test_fcn_returns_at_most_max_grasps_and_the_best_first(model, frame):
    policy = make("fcn", model, max_grasps=7)
    grasps = policy.plan(frame).grasps
    assert len(grasps) == 7
    full = make("fcn", model, max_grasps=100_000).rank(frame)
    assert [g.score for g in grasps] == [g.score for g in full[:7]]


def test_fcn_plan_hands_on_the_quality_map_behind_its_ranking(model, frame):
    policy = make("fcn", model, max_grasps=5)
    plan = policy.plan(frame)
    probs, us, vs = policy.success_map(frame)
    q = plan.quality
    assert q is not None and q.scores.shape == probs.shape == (angles.N_BINS, len(vs), len(us))
    assert np.allclose(q.scores, probs) and np.allclose(q.us, us) and np.allclose(q.vs, vs)
    assert plan.grasps[0].score <= float(q.scores.max())


def test_sampling_cnn_matches_the_fcn_density_and_is_seeded(model, frame):
    fcn = make("fcn", model)
    probs, _, _ = fcn.success_map(frame)
    a = make("sampling_cnn", model, seed=4, max_grasps=100_000)
    n = a.density_samples(frame)
    assert n == probs.shape[1] * probs.shape[2]
    grasps = a.rank(frame)
    assert len(grasps) == n * 18
    assert all(BIN[0] <= g.u <= BIN[2] - 1 and BIN[1] <= g.v <= BIN[3] - 1 for g in grasps)
    b = make("sampling_cnn", model, seed=4, samples=50, max_grasps=10)
    c = make("sampling_cnn", model, seed=4, samples=50, max_grasps=10)
    assert b.rank(frame) == c.rank(frame)


def test_sampling_scores_a_crop_as_the_network_does(model, frame):
    """The head evaluated as linear layers equals the conv head on one crop."""
    policy = make("sampling_cnn", model)
    crops = policy.crops(frame, np.array([500.0, 640.0]), np.array([300.0, 360.0]))
    with torch.inference_mode():
        direct = policy.net.success_map(torch.from_numpy(np.ascontiguousarray(crops)))[:, :, 0, 0].numpy()
    assert np.allclose(policy.score(crops), direct, atol=1e-5)


def test_choosing_heuristic_or_validating_fcn_never_imports_torch():
    code = (
        "import sys\n"
        "from controller.config.compose import build_config\n"
        "from controller.config import registry\n"
        "cfg = build_config({'policy': {'type': 'fcn', 'model': 'x.safetensors'}}, '<t>')\n"
        "cfg = build_config({'policy': {'type': 'heuristic'}}, '<t>')\n"
        "registry.policies.entry('heuristic').factory_for(None)(cfg.policy, cfg.context)\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_a_frame_at_half_the_training_width_gets_half_the_crop(model):
    """Objects are half as many pixels wide at 640x360: crops (and the grid) shrink with them."""
    rgb = np.random.default_rng(1).integers(0, 255, (360, 640, 3), dtype=np.uint8)
    small = Observation(rgb, None, CameraModel(Intrinsics.d435().scaled(640, 360)), (150, 50, 500, 300))
    policy = make("fcn", model)
    _, us, vs = policy.success_map(small)
    assert policy.crop_px == 80 and policy.scale == 1.0
    assert np.allclose(np.diff(us), 4, atol=0.6)
    assert abs(us[0] - 150) <= 1 and abs(vs[0] - 50) <= 1


@pytest.mark.parametrize("kind", ["fcn", "sampling_cnn"])
def test_grasps_whose_open_fingers_would_land_on_the_walls_are_dropped(model, frame, kind):
    from policies.base import fingers_in_bin

    spanned = Observation(frame.rgb, None, frame.camera, BIN, open_span_px=300.0)
    extra = {"samples": 500, "seed": 0} if kind == "sampling_cnn" else {}
    kept = make(kind, model, max_grasps=100_000, **extra).rank(spanned)
    assert kept and all(fingers_in_bin(g, spanned) for g in kept)
    everything = make(kind, model, max_grasps=100_000, inside_bin=False, **extra).rank(spanned)
    assert len(everything) > len(kept)
    assert not all(fingers_in_bin(g, spanned) for g in everything)


def _floor_scene(depth: bool = True) -> Observation:
    """A 64 x 64 frame: bin floor 1.0 m away, one 20 x 20 px box standing 5 cm on it at (40..60, 10..30)."""
    d = np.full((64, 64), 1.0, np.float32)
    d[10:30, 40:60] = 0.95
    cam = CameraModel(Intrinsics(64, 64, 60.0, 60.0, 31.5, 31.5))
    return Observation(np.zeros((64, 64, 3), np.uint8), d if depth else None, cam, (0, 0, 64, 64))


def test_above_floor_tells_an_object_from_bare_floor_and_judges_nothing_without_depth():
    from policies.base import above_floor

    u, v = np.array([50.0, 10.0, 50.0]), np.array([20.0, 50.0, 50.0])
    assert above_floor(_floor_scene(), u, v, 0.01).tolist() == [True, False, False]
    assert above_floor(_floor_scene(), u, v, 0.06).tolist() == [False, False, False]   # 5 cm is under 6
    assert above_floor(_floor_scene(depth=False), u, v, 0.01).tolist() == [True, True, True]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_floor_of_a_noisy_depth_image_is_its_floor_not_its_far_noise(seed):
    """The D435's 2.4 mm at 1 m: the 95th percentile of the depths lies ~4 mm past the floor, which
    used to put one bare floor pixel in a hundred above the 1 cm gate (docs/results.md)."""
    from policies.base import floor_depth

    rng = np.random.default_rng(seed)   # seeds recorded: 0, 1, 2
    d = (1.0 + rng.normal(0.0, 0.0024, (400, 400))).astype(np.float32)
    d[50:200, 50:250] -= 0.06    # objects on a third of the bin, 6 and 2 cm tall
    d[250:330, 100:300] -= 0.02
    d[rng.random(d.shape) < 0.02] = 0.0   # holes
    floor = floor_depth(d)
    assert abs(floor - 1.0) < 0.0005
    bare = np.ones(d.shape, bool)
    bare[50:200, 50:250] = bare[250:330, 100:300] = False
    standing = (d > 0) & (d < floor - 0.01)
    assert standing[bare].mean() < 1e-4
    low = d[250:330, 100:300]
    assert standing[250:330, 100:300][low > 0].mean() > 0.99
    assert floor_depth(np.where(d > 0, np.round(d, 3), 0)) == pytest.approx(1.0, abs=0.001)   # 1 mm units


def test_ranked_drops_grasps_centred_on_bare_floor_only_when_asked():
    from policies.fcn.policy import ranked

    u, v = np.array([50.0, 10.0]), np.array([20.0, 50.0])
    scores = np.tile(np.array([0.2, 0.9]), (angles.N_BINS, 1))      # the floor centre scores higher
    on = ranked(scores, u, v, _floor_scene(), limit=100, min_height_m=0.01)
    assert {(g.u, g.v) for g in on} == {(50.0, 20.0)} and len(on) == angles.N_BINS
    off = ranked(scores, u, v, _floor_scene(), limit=100)
    assert (off[0].u, off[0].v) == (10.0, 50.0) and len(off) == 2 * angles.N_BINS


@pytest.mark.parametrize("kind", ["fcn", "sampling_cnn"])
def test_min_score_offers_only_grasps_scored_at_least_it_and_nothing_when_none_is(model, frame, kind):
    extra = {"samples": 500, "seed": 0} if kind == "sampling_cnn" else {}
    everything = make(kind, model, max_grasps=100_000, **extra).rank(frame)
    scores = sorted(g.score for g in everything)
    middle = scores[len(scores) // 2]
    kept = make(kind, model, max_grasps=100_000, min_score=middle, **extra).rank(frame)
    assert kept and all(g.score >= middle for g in kept)
    assert len(kept) == sum(s >= middle for s in scores)
    assert make(kind, model, min_score=min(1.0, scores[-1] + 1e-6), **extra).rank(frame) == []


def test_ranked_keeps_a_grasp_scored_exactly_min_score():
    from policies.fcn.policy import ranked

    u, v = np.array([50.0, 10.0]), np.array([20.0, 50.0])
    scores = np.tile(np.array([0.5, 0.4]), (angles.N_BINS, 1))
    kept = ranked(scores, u, v, _floor_scene(depth=False), limit=100, min_score=0.5)
    assert {(g.u, g.v) for g in kept} == {(50.0, 20.0)} and len(kept) == angles.N_BINS
