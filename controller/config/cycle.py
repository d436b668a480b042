"""The `[cycle]` section: how the runner drives the pick cycle (limits, failure memory, time bounds,
exploration, the pick height) and where its threads run."""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, field_validator

from adapters.core.config import StrictModel

MAX_TIMEOUT_S = 86400.0   # a day: waits are computed as monotonic + bound (x the faults limit); 1e300 overflows


class Timeouts(StrictModel):
    """Bound, in seconds, on the adapter calls made in each state (at most a day)."""

    scene: float = Field(default=120.0, gt=0, le=MAX_TIMEOUT_S)
    """idle: emptying the bin and dropping a new pile."""
    observe: float = Field(default=10.0, gt=0, le=MAX_TIMEOUT_S)
    """observe: the capture and the objects-left count."""
    plan: float = Field(default=30.0, gt=0, le=MAX_TIMEOUT_S)
    """plan: the policy's plan (a learned policy's first pass loads its model)."""
    approach: float = Field(default=20.0, gt=0, le=MAX_TIMEOUT_S)
    """approach: the motion down to the grasp."""
    close: float = Field(default=10.0, gt=0, le=MAX_TIMEOUT_S)
    """close: the gripper closing."""
    lift: float = Field(default=20.0, gt=0, le=MAX_TIMEOUT_S)
    """lift: the motion up with what is held."""
    verify: float = Field(default=10.0, gt=0, le=MAX_TIMEOUT_S)
    """verify: the views and the gripper's width."""
    place: float = Field(default=30.0, gt=0, le=MAX_TIMEOUT_S)
    """place: carrying to the place bin (or back) and letting go."""
    reset: float = Field(default=30.0, gt=0, le=MAX_TIMEOUT_S)
    """reset: opening the gripper and going home after a miss or a fault."""
    push: float = Field(default=30.0, gt=0, le=MAX_TIMEOUT_S)
    """push: closing the fingers, the push there and back, and the frame after it (`[policy] push`)."""


class CycleConfig(StrictModel):
    consecutive_failures_limit: int = Field(default=2, ge=1, le=1_000_000)
    """End a trial after this many failed attempts in a row (VGN's protocol uses 2)."""
    consecutive_faults_limit: int = Field(default=3, ge=1, le=1000)
    """Stop after this many faults in a row, recovery notwithstanding."""
    consecutive_pushes_limit: int = Field(default=3, ge=1, le=1000)
    """With `[policy] push`: at most this many pushes with no grasp attempt between them; then a plan
    with no grasp ends the trial `no_grasp` as it does without pushes."""
    failure_memory_px: float = Field(default=8.0, ge=0, le=100_000)
    """A grasp within this distance of one that failed in this trial, ..."""
    failure_memory_angle_deg: float = Field(default=10.0, ge=0, le=90)
    """... and within this angle of it, is not tried again."""
    timeouts: Timeouts = Timeouts()
    top_k: int = Field(default=1, ge=1, le=1000)
    """Explore: choose uniformly among the policy's k best untried grasps instead of always the best."""
    explore_weighted: bool = False
    """Explore: choose among the k best in proportion to the policy's scores, not uniformly."""
    explore_random: float = Field(default=0.0, ge=0, le=1)
    """Explore: this share of attempts takes a grasp drawn uniformly from all the policy offers (untried),
    so that a learning cell samples its own mistakes too (`graspcell learn`'s guided rounds)."""
    pick_height_m: float | None = Field(default=None, ge=0, le=0.5)
    """Send the fingertips to this height above the bin floor at every grasp, whatever the camera
    sees there, as the paper's code did (DeepClaw picks at a constant z per task: 4 cm in its
    robot frame for random collection, 2.5 cm for the heuristic). Default: below the top seen at the
    grasp point by the world's insertion depth."""
    pin_cpu: int | Literal["auto"] | None = None
    """Pin the runner and adapter-worker threads to this CPU (`auto`: one no other cell on this host has
    taken, the lowest such): their hand-offs (7 per cycle) then cost a switch on one CPU instead of
    waking an idle one, ~3x more cycles per second here. Off unless set: threads an adapter starts from
    the worker inherit the pin."""

    @field_validator("pin_cpu")
    @classmethod
    def _cpu_of_this_host(cls, cpu):
        if isinstance(cpu, int) and hasattr(os, "sched_getaffinity"):
            allowed = os.sched_getaffinity(0)
            if cpu not in allowed:
                raise ValueError(f"CPU {cpu} is not one this process may run on; allowed: "
                                 f"{', '.join(map(str, sorted(allowed)))}, or 'auto'")
        elif isinstance(cpu, int) and cpu < 0:
            raise ValueError("must be a CPU number >= 0, or 'auto'")
        return cpu
