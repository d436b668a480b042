"""The listener interface, and the bridge that feeds it from the machine's own listener hooks."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from controller.machine import INJECTED_KWARGS

if TYPE_CHECKING:  # pragma: no cover
    from controller.runner import Runner


class CycleListener:
    """Override what you need. `runner` gives the context: cell id, trial, gripper, policy, machine."""

    def on_run_start(self, runner: "Runner") -> None: ...

    def on_trial_start(self, runner: "Runner") -> None: ...

    def on_transition(self, runner: "Runner", event: str, source: str, target: str, data: dict[str, Any]) -> None: ...

    def on_attempt(self, runner: "Runner", record: dict[str, Any]) -> None: ...

    def on_summary(self, runner: "Runner", summary: dict[str, Any]) -> None:
        """After each attempt and at the end of each trial (`summary["done"]`)."""

    def on_run_end(self, runner: "Runner", totals: dict[str, Any]) -> None: ...




class MachineBridge:
    """A python-statemachine listener: turns transitions into `CycleListener` calls."""

    def __init__(self, runner: "Runner"):
        self.runner = runner

    def after_transition(self, event: str, source: Any, target: Any, **kwargs: Any) -> None:
        data = {k: v for k, v in kwargs.items() if k not in INJECTED_KWARGS}
        self.runner._transitioned(str(event), source.id, target.id, data)
