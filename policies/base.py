"""The Policy interface and the Grasp it proposes."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

from adapters.base import Observation


@dataclass(frozen=True)
class Grasp:
    """A top-down parallel-jaw grasp in image pixels: centre (u, v), closing direction `angle`
    (radians in [0, pi), measured from +u towards +v), and the policy's score (higher is better)."""

    u: float
    v: float
    angle: float
    score: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "angle", self.angle % math.pi)


@dataclass(frozen=True)
class Plan:
    grasps: list[Grasp]   # best first
    t_c_s: float          # wall clock from image in hand to ranking done


class Policy(ABC):
    """Ranks grasps for an observation. Construct without I/O; `load()` reads models."""

    name: str = ""

    def load(self) -> None:
        pass

    def plan(self, observation: Observation) -> Plan:
        start = time.perf_counter()
        grasps = self.rank(observation)
        return Plan(grasps, time.perf_counter() - start)

    @abstractmethod
    def rank(self, observation: Observation) -> list[Grasp]:
        """Candidate grasps, best first; an empty list means no grasp found."""
