"""Shared test helpers: scripted configs and a recorder of what the cycle did."""

from __future__ import annotations

import copy
import os
from typing import Any

import pytest
import structlog

from controller.cycle.commands import CommandQueue
from controller.config.compose import build_config
from controller.cycle.listener import CycleListener

SCRIPTED = {
    "world": {"type": "scripted"},
    "gripper": {"type": "scripted"},   # answers as omni4 (its default profile)
    "policy": {"type": "scripted"},
    "bus": {"enabled": False},
}


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def scripted_config(**sections: dict[str, Any]):
    """A resolved Config for the scripted cell, with `sections` merged over it."""
    return build_config(deep_merge(SCRIPTED, sections), "<test>")


class Trace(CycleListener):
    """Records every transition (with the gripper mounted at that moment), attempt and summary; steers
    the run through its command queue (`on_enter`: target state -> callable(commands), called once)."""

    def __init__(self, on_enter: dict[str, Any] | None = None):
        self.transitions: list[tuple[str, str, str]] = []
        self.grippers: list[tuple[str, str]] = []
        self.attempts: list[dict[str, Any]] = []
        self.pushes: list[dict[str, Any]] = []
        self.summaries: list[dict[str, Any]] = []
        self.on_enter = on_enter or {}
        self.commands = CommandQueue()   # give it to the runner: Runner(cell, [trace], commands=trace.commands)

    @property
    def states(self) -> list[str]:
        return [t for _, _, t in self.transitions]

    @property
    def moves(self) -> list[str]:
        """States entered, without the self-transitions that only take note of a request."""
        return [t for _, s, t in self.transitions if s != t]

    @property
    def events(self) -> list[str]:
        return [e for e, _, _ in self.transitions]

    def on_transition(self, view, event, source, target):
        self.transitions.append((event, source, target))
        self.grippers.append((target, view.gripper))
        hook = self.on_enter.pop(target, None)
        if hook is not None:
            hook(self.commands)

    def on_attempt(self, view, attempt):
        self.attempts.append(attempt.json)

    def on_push(self, view, push):
        self.pushes.append(push.json)

    def on_summary(self, view, summary):
        self.summaries.append(summary)


def run_scripted(trials: int = 1, trace: Trace | None = None, **sections: dict[str, Any]):
    """Run the scripted cell; returns (trace, runner, totals)."""
    from controller.cycle.cell import Cell
    from controller.cycle.runner import Runner

    cfg = scripted_config(**sections)
    trace = trace or Trace()
    with Cell(cfg) as cell:
        runner = Runner(cell, [trace], commands=trace.commands)
        totals = runner.run(trials=trials)
    return trace, runner, totals


HARDWARE_SKIP = ("needs the real cell: GRASPCELL_CELL=config/cells/ur5_rg6_d435.toml pytest -m hardware "
                 "(docs/real-cell.md)")


def pytest_collection_modifyitems(config, items):
    """`hardware` tests run only against a cell named by GRASPCELL_CELL; elsewhere they are skipped
    with the reason shown (not deselected, so the report says what was not tested)."""
    if os.environ.get("GRASPCELL_CELL"):
        return
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(pytest.mark.skip(reason=HARDWARE_SKIP))


@pytest.fixture(autouse=True)
def _fresh_logging():
    """A test that configured logging onto its captured stream must not leave it to the next one."""
    yield
    structlog.reset_defaults()


@pytest.fixture
def trace() -> Trace:
    return Trace()
