"""The random policy: grasps drawn uniformly in the bin, the data collector's default (as in the paper).

    [policy]
    type = "random"
    candidates = 1     # grasps drawn per plan
    seed = 7           # optional; default: the cell's seed

Each plan draws `candidates` grasps: (u, v) uniform over the bin region (less `margin_px`) and the
closing angle uniform in [0, pi); with `inside_bin` (the default) a draw whose open fingers would
land on the bin's walls is drawn again (the paper's collector sampled its workspace, where the
fingers fit; a finger on the rim is a protective stop that teaches nothing). The draws come from one
generator seeded once, so the same seed and the same sequence of plans give the same grasps. All
candidates score 0: the order is the draw order and means nothing.
"""

from __future__ import annotations

import math
import random
from typing import Literal

from pydantic import Field

from adapters.core.config import CellContext
from adapters.core.values import Observation
from policies.base import Grasp, Policy, fingers_in_bin
from policies.config import PolicyConfig


MAX_REDRAWS = 100


class RandomPolicyConfig(PolicyConfig):
    type: Literal["random"] = "random"
    candidates: int = Field(default=1, ge=1, le=1000)
    """Grasps drawn per plan (more than one lets the failure memory skip a repeat)."""
    margin_px: int = Field(default=0, ge=0, le=500)
    """Pixels kept clear of each side of the bin region (the walls)."""
    inside_bin: bool = True
    """Redraw grasps whose open fingers would land outside the bin region (needs the world to report
    the fingers' open span; ignored when it does not)."""


class RandomPolicy(Policy):
    name = "random"

    def __init__(self, cfg: RandomPolicyConfig, context: CellContext):
        self.cfg = cfg
        self.seed: int = cfg.seed_or(context.seed)
        self._rng = random.Random(self.seed)

    def rank(self, observation: Observation) -> list[Grasp]:
        u0, v0, u1, v1 = observation.search_region
        m = self.cfg.margin_px
        # pixel centres run from u0 to u1 - 1; a margin too wide for the region collapses to its middle
        lo_u, hi_u = _span(u0 + m, u1 - 1 - m)
        lo_v, hi_v = _span(v0 + m, v1 - 1 - m)
        draw = self._rng.uniform
        out = []
        for _ in range(self.cfg.candidates):
            for _ in range(MAX_REDRAWS):
                grasp = Grasp(draw(lo_u, hi_u), draw(lo_v, hi_v), draw(0.0, math.pi), score=0.0)
                if not self.cfg.inside_bin or fingers_in_bin(grasp, observation):
                    break
            out.append(grasp)   # after MAX_REDRAWS misses (a bin narrower than the gripper): the last draw
        return out


def _span(lo: float, hi: float) -> tuple[float, float]:
    if hi < lo:
        mid = (lo + hi) / 2
        return mid, mid
    return lo, hi
