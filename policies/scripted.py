"""The scripted policy: proposes fixed or seeded-random grasps, or fails, as it is told.

    [policy]
    type = "scripted"
    script = ["grasp", "grasp", "none", "error", "timeout"]   # one entry per plan, cycled

`grasp` ranks `candidates` grasps (the same ones every time when `fixed`, so the failure memory can
be exercised), `none` finds nothing, `error` raises, `timeout` blocks for `hang_s`.
"""

from __future__ import annotations

import math
import random
import time
from typing import Literal

from pydantic import Field

from adapters.core.config import CellContext
from adapters.core.values import Observation
from policies.base import Grasp, Policy
from policies.config import PolicyConfig

Entry = Literal["grasp", "none", "error", "timeout"]


class ScriptedPolicyConfig(PolicyConfig):
    type: Literal["scripted"] = "scripted"
    script: list[Entry] = Field(default=["grasp"], min_length=1)
    candidates: int = Field(default=3, ge=1, le=1000)
    fixed: bool = True
    """Rank the same candidates every time (off: new seeded-random ones each plan)."""
    hang_s: float = Field(default=60.0, gt=0)


class ScriptedPolicyError(Exception):
    pass


class ScriptedPolicy(Policy):
    name = "scripted"

    def __init__(self, cfg: ScriptedPolicyConfig, context: CellContext):
        self.cfg = cfg
        self._rng = random.Random(cfg.seed_or(context.seed))
        self._calls = 0
        self._fixed: list[Grasp] | None = None

    def rank(self, observation: Observation) -> list[Grasp]:
        entry = self.cfg.script[self._calls % len(self.cfg.script)]
        self._calls += 1
        if entry == "none":
            return []
        if entry == "error":
            raise ScriptedPolicyError("scripted policy error")
        if entry == "timeout":
            time.sleep(self.cfg.hang_s)
        if self.cfg.fixed and self._fixed is not None:
            return self._fixed
        grasps = self._draw(observation)
        if self.cfg.fixed:
            self._fixed = grasps
        return grasps

    def _draw(self, observation: Observation) -> list[Grasp]:
        u0, v0, u1, v1 = observation.search_region
        n = self.cfg.candidates
        grasps = [
            Grasp(self._rng.uniform(u0, u1 - 1), self._rng.uniform(v0, v1 - 1),
                  self._rng.uniform(0, math.pi), score=1.0 - i / n)
            for i in range(n)
        ]
        return grasps
