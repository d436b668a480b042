"""The values the cycle hands its listeners: the chosen grasp, a plan, one finished attempt, a trial
summary. An `Attempt` is one frozen value from the runner to every listener; it becomes JSON only at
the edges (`Attempt.json`: the journal, the bus, results files; the dataset recorder crops its
observation). Their payloads: docs/bus.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

from adapters.core.values import Observation, Outcome, PushOutcome, PushTarget, ToolTarget
from controller.cycle.metrics import Tally
from policies.base import Grasp, Push, QualityMap


@dataclass(frozen=True)
class ChosenGrasp:
    grasp: Grasp          # in the pixels of the observation it was planned on
    target: ToolTarget    # where the tool goes, table frame
    rank: int             # its place in the policy's ranking

    def as_dict(self) -> dict[str, float]:
        g, t = self.grasp, self.target
        return {
            "u_px": round(g.u, 2), "v_px": round(g.v, 2), "angle_rad": round(g.angle, 5),
            "x_m": round(t.x_m, 5), "y_m": round(t.y_m, 5), "z_m": round(t.z_m, 5),
            "yaw_rad": round(t.yaw_rad, 5), "score": round(float(g.score), 5), "rank": self.rank,
        }


@dataclass(frozen=True)
class ChosenPush:
    push: Push            # in the pixels of the observation it was planned on
    target: PushTarget    # where the tool goes, table frame

    def as_dict(self) -> dict[str, Any]:
        p, t = self.push, self.target
        return {
            "u_px": round(p.u, 2), "v_px": round(p.v, 2), "angle_rad": round(p.angle, 5),
            "length_m": round(p.length_m, 4), "height_m": round(p.height_m, 4),
            "x_m": round(t.x_m, 5), "y_m": round(t.y_m, 5), "z_m": round(t.z_m, 5), "yaw_rad": round(t.yaw_rad, 5),
            "score": round(float(p.score), 5), "reason": p.reason, "object": p.object,
            "press": p.press,
        }


@dataclass(frozen=True)
class Plan:
    """What the policy made of one observation: the grasp chosen (None: no grasp left to try), its
    quality map when it has one (the fcn's), and t_c."""

    observation: Observation
    chosen: ChosenGrasp | None
    quality: QualityMap | None
    t_c_s: float
    push: ChosenPush | None = None   # the push planned instead of a grasp (`[policy] push`)


@dataclass(frozen=True)
class Attempt:
    """One finished attempt, as the runner saw it end."""

    number: int                          # numbered across the run
    trial: int
    scene_seed: int
    objects: str                         # the object set of the scene
    gripper: str
    policy: str
    grasp: ChosenGrasp | None            # None only for an attempt the machine was driven through by hand
    outcome: Outcome
    t_c_s: float
    t_e_s: float
    observation: Observation | None = None   # the frame the grasp was planned on
    verdict: dict[str, Any] | None = None    # the verify step's decision and what it measured
    truth: dict[str, Any] | None = None      # the simulator's ground truth (None on a real cell)
    views: tuple[Any, Any] | None = None     # what the verdict compared (before, after)
    fault: str | None = None                 # the fault that ended it (timeout, error)

    kind = "grasp"

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS

    @cached_property
    def json(self) -> dict[str, Any]:
        """The `graspcell.attempt/1` fields (docs/bus.md), built once for every edge that writes it."""
        return {
            "attempt": self.number,
            "kind": "grasp",
            "trial": self.trial,
            "grasp": self.grasp.as_dict() if self.grasp is not None else None,
            "success": self.success,
            "outcome": self.outcome.value,
            "t_c_s": self.t_c_s,
            "t_e_s": self.t_e_s,
            "gripper": self.gripper,
            "policy": self.policy,
            "truth": self.truth,
            "verdict": self.verdict,
            "fault": self.fault,
            "scene_seed": self.scene_seed,
            "objects": self.objects,
        }


@dataclass(frozen=True)
class PushAttempt:
    """One finished push, as the runner saw it end. Pushes are numbered apart from grasp attempts
    (1, 2, ... across the run) and tallied apart; on the bus and in the journals they are attempt
    records with `kind: "push"` (docs/bus.md)."""

    number: int
    trial: int
    scene_seed: int
    objects: str
    gripper: str
    policy: str
    push: ChosenPush | None
    outcome: PushOutcome
    t_c_s: float
    t_e_s: float
    observation: Observation | None = None   # the frame the push was planned on
    after: Observation | None = None         # the frame the push's outcome was judged on
    moved: bool | None = None                # the corridor's depth changed (also when force stopped it)
    truth: dict[str, Any] | None = None
    fault: str | None = None

    kind = "push"
    success = False   # a push is never a pick

    @cached_property
    def json(self) -> dict[str, Any]:
        return {
            "attempt": self.number,
            "kind": "push",
            "trial": self.trial,
            "grasp": None,
            "push": self.push.as_dict() if self.push is not None else None,
            "success": False,
            "outcome": self.outcome.value,
            "moved": self.moved,
            "t_c_s": self.t_c_s,
            "t_e_s": self.t_e_s,
            "gripper": self.gripper,
            "policy": self.policy,
            "truth": self.truth,
            "fault": self.fault,
            "scene_seed": self.scene_seed,
            "objects": self.objects,
        }


def trial_summary(trial: int, tally: Tally, *, objects_left: int | None,
                  done: bool, reason: str | None) -> dict[str, Any]:
    t = tally.totals()
    return {
        "trial": trial,
        "attempts": t["attempts"],
        "successes": t["successes"],
        "failures": t["failures"],
        "success_rate": t["success_rate"],
        "success_rate_ci95": t["success_rate_ci95"],
        "mean_t_c_s": t["mean_t_c_s"],
        "mean_t_e_s": t["mean_t_e_s"],
        "mpph": t["mpph"],
        "pushes": t["pushes"],
        "objects_left": objects_left,
        "done": done,
        "reason": reason,
    }
