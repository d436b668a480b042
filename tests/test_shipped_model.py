"""The shipped model (config/default.toml's [policy] model) loads, keeps within two attempts of the
heuristic and is far above random grasps.

A small fixed scene set on the real pybullet cell through the ordinary cycle (`graspcell eval
clutter`): seed 21, 2 trials of 10 attempts on 10 objects from YCB Level-1 + Level-2, omni4, every
other setting from the default config. The seed was fixed before either policy ran on it; it is
none of the collection's seeds (those are derived, docs/collect.md) nor of docs/results.md's
evaluation (3 and 1009).
"""

from __future__ import annotations

import pytest

from controller.config.compose import load_config
from controller.jobs.eval import eval_clutter

pytest.importorskip("pybullet")
pytest.importorskip("torch")

SCENES = ["task.trials=2", "task.attempts=10", "bus.enabled=false", "bus.publish_frames=false",
          "bus.publish_maps=false", "log.level=warning"]


def _rate(tmp_path, *sets: str) -> float:
    cfg = load_config(None, [*SCENES, *sets])
    totals = eval_clutter(cfg, out=tmp_path, seeds=[21], print_table=lambda _t: None)["totals"]
    assert totals["attempts"] > 0
    return totals["successes"] / totals["attempts"]


# On fresh scenes the shipped model leads the heuristic by about 15 points (73.1% against 56.5%,
# docs/results.md), but this test has about 19 attempts a policy, where one attempt is 5 points: it
# asks what a broken model (a wrong angle convention, a bad crop, weights that do not load) would fail,
# which is to fall towards random grasps (about 20% in this world): no more than two attempts under
# the heuristic, and a wide margin over random. ("Not below the heuristic" failed by one attempt, 16
# against 17 of 19, when a detail of the world's lift was varied: a draw, not a broken model.)
HEURISTIC_SLACK = 2 / 19


@pytest.mark.sim
def test_the_shipped_model_loads_keeps_up_with_the_heuristic_and_beats_random(tmp_path):
    cfg = load_config(None, [])
    assert cfg.policy.type == "fcn" and cfg.policy.model
    model = _rate(tmp_path / "fcn", "policy.threads=1")
    heuristic = _rate(tmp_path / "heuristic", "policy.type=heuristic")
    random = _rate(tmp_path / "random", "policy.type=random")
    assert model >= heuristic - HEURISTIC_SLACK - 1e-9, (model, heuristic)
    assert model >= random + 0.25, (model, random)
