"""The random policy: uniform in the bin region and in angle, seeded, replayable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adapters.core.values import Observation
from adapters.core.camera import CameraModel, Intrinsics
from adapters.core.errors import ConfigError
from policies.random import RandomPolicy
from tests.conftest import scripted_config

REGION = (200, 100, 1000, 600)


def observe(region=REGION) -> Observation:
    return Observation(np.full((720, 1280, 3), 255, np.uint8), None, CameraModel(Intrinsics.d435()), region)


def policy(seed: int = 0, **cfg) -> RandomPolicy:
    c = scripted_config(cell={"seed": seed}, policy={"type": "random", **cfg})
    return RandomPolicy(c.policy, c.context)


def draws(p: RandomPolicy, plans: int, region=REGION) -> list:
    obs = observe(region)
    return [g for _ in range(plans) for g in p.rank(obs)]


def test_candidates_per_plan_inside_the_bin_with_angles_in_range():
    grasps = policy(candidates=5).rank(observe())
    assert len(grasps) == 5
    grasps = draws(policy(candidates=5), 200)
    u0, v0, u1, v1 = REGION
    assert all(u0 <= g.u <= u1 - 1 and v0 <= g.v <= v1 - 1 for g in grasps)
    assert all(0 <= g.angle < math.pi for g in grasps)
    assert all(g.score == 0.0 for g in grasps)


def test_uniform_over_the_region_and_the_angle():
    grasps = draws(policy(seed=3, candidates=10), 400)      # 4000 draws, fixed seed: not flaky
    u = np.array([g.u for g in grasps])
    v = np.array([g.v for g in grasps])
    a = np.array([g.angle for g in grasps])
    for values, lo, hi in ((u, 200, 999), (v, 100, 599), (a, 0, math.pi)):
        counts, _ = np.histogram(values, bins=10, range=(lo, hi))
        expected = len(values) / 10
        chi2 = float(((counts - expected) ** 2 / expected).sum())
        assert chi2 < 27.9, (counts, chi2)   # chi-square, 9 degrees of freedom, p = 0.001
        assert values.min() < lo + 0.02 * (hi - lo) and values.max() > hi - 0.02 * (hi - lo)


def test_same_seed_same_grasps_other_seed_other_grasps():
    a, b, c = draws(policy(seed=11), 20), draws(policy(seed=11), 20), draws(policy(seed=12), 20)
    assert a == b
    assert a != c


def test_policy_seed_wins_over_the_cell_seed():
    assert policy(seed=5).seed == 5
    c = scripted_config(cell={"seed": 5}, policy={"type": "random", "seed": 9})
    p = RandomPolicy(c.policy, c.context)
    assert p.seed == 9
    assert draws(p, 10) == draws(policy(seed=9), 10)


def test_without_a_region_the_whole_frame_is_the_bin():
    grasps = draws(policy(candidates=20), 20, region=None)
    assert all(0 <= g.u <= 1279 and 0 <= g.v <= 719 for g in grasps)
    assert max(g.u for g in grasps) > 1000 and min(g.v for g in grasps) < 100


def test_margin_keeps_clear_of_the_walls_and_collapses_when_too_wide():
    grasps = draws(policy(candidates=20, margin_px=50), 20)
    assert all(250 <= g.u <= 949 and 150 <= g.v <= 549 for g in grasps)
    narrow = draws(policy(margin_px=300), 5, region=(0, 0, 400, 720))
    assert {round(g.u, 6) for g in narrow} == {199.5}


def test_config_is_checked():
    with pytest.raises(ConfigError, match="policy.candidates"):
        scripted_config(policy={"type": "random", "candidates": 0})
    with pytest.raises(ConfigError, match="policy.margin_px"):
        scripted_config(policy={"type": "random", "margin_px": -1})


def _with_span(span_px: float, region=REGION) -> Observation:
    obs = observe(region)
    return Observation(obs.rgb, None, obs.camera, region, open_span_px=span_px)


def test_grasps_whose_open_fingers_would_land_on_a_wall_are_drawn_again():
    span = 300.0
    obs = _with_span(span)
    drawer = policy(seed=3)
    grasps = [g for _ in range(300) for g in drawer.rank(obs)]
    u0, v0, u1, v1 = REGION
    for g in grasps:
        for s in (-1, 1):   # both ends of the open span stay inside the region
            assert u0 <= g.u + s * span / 2 * math.cos(g.angle) <= u1
            assert v0 <= g.v + s * span / 2 * math.sin(g.angle) <= v1
    # and the draws still cover the region's corners in some direction (not a shrunken box):
    # near a long wall, only angles running along it are left
    near_top = [g for g in grasps if g.v < v0 + 60]
    assert near_top and all(abs(math.sin(g.angle)) < 0.45 for g in near_top)


def test_without_a_span_or_with_inside_bin_off_the_draws_are_uniform_in_the_region():
    a, b = policy(seed=3), policy(seed=3, inside_bin=False)
    a = [g for _ in range(50) for g in a.rank(observe())]
    b = [g for _ in range(50) for g in b.rank(_with_span(300.0))]
    assert a == b


def test_a_bin_narrower_than_the_open_fingers_still_gives_a_grasp():
    grasps = policy(seed=1).rank(_with_span(5000.0))
    assert len(grasps) == 1
