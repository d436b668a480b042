"""The listener interface, the read-only snapshot listeners see, and the bridge from the machine.

Listeners watch; none of them steers. Each hook gets a `CycleView`: a frozen snapshot of the cycle
that the runner builds once per change (every transition, a request taken, a swap applied), shared
by all listeners. What happened comes as typed values (controller/cycle/records.py): a `Plan` after
each planning step, an `Attempt` when an attempt ends, a `PushAttempt` when a push does; the machine's events carry only what the
machine itself decides on. A listener that must end the run (a dataset that is full, a collection that makes
no progress) puts `stop` on the runner's `CommandQueue` (controller/cycle/commands.py), like any command.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, NamedTuple

from controller.config.compose import Config

if TYPE_CHECKING:  # pragma: no cover
    from adapters.core.values import Observation
    from controller.cycle.records import Attempt, Plan, PushAttempt


class CycleView(NamedTuple):
    """The cycle as the runner thread last published it: immutable, safe to read from any thread.
    (A named tuple: built on every transition, it costs a fifth of a frozen dataclass.)"""

    cell_id: str
    trial: int                     # 0 before the first trial
    scene_seed: int
    state: str                     # the machine's state ("idle" before the first trial)
    attempt: int | None            # the attempt in flight or just ended (numbered across the run)
    gripper: str                   # the finger configuration mounted now
    policy: str                    # the policy type planning now
    objects_left: int | None       # as the world last reported it (None until the trial's scene exists)
    pause_requested: bool          # a pause taken note of, honoured when the attempt ends
    end_requested: str | None      # a stop/reset taken note of ("stopped", "reset"), likewise
    stopping: bool                 # a `stop` was taken: the run ends with this trial
    pending_gripper: str | None    # a swap waiting for the next observe
    pending_policy: str | None
    cfg: Config                    # the live config (follows the hot swaps)
    push: int | None = None        # the push in flight or just ended (numbered across the run, apart)

    @property
    def ending(self) -> bool:
        """Whether the trial is ending (a stop or reset was taken)."""
        return self.stopping or bool(self.end_requested)

    @property
    def pending(self) -> dict[str, Any]:
        """Requests taken but not applied yet (the `pending` field of the state message)."""
        out: dict[str, Any] = {}
        if self.pause_requested:
            out["pause"] = True
        if self.ending:
            out["stop"] = self.end_requested or "stopped"
        if self.pending_gripper is not None:
            out["gripper"] = self.pending_gripper
        if self.pending_policy is not None:
            out["policy"] = self.pending_policy
        return out


class CycleListener:
    """Override what you need; `view` is the cycle at that moment (cell id, trial, state, gripper, ...)."""

    def on_run_start(self, view: CycleView) -> None: ...

    def on_trial_start(self, view: CycleView) -> None: ...

    def on_observe(self, view: CycleView, observation: Observation) -> None:
        """Each frame the cycle observes, before it decides on it (the bin may be clear)."""

    def on_transition(self, view: CycleView, event: str, source: str, target: str) -> None: ...

    def on_plan(self, view: CycleView, plan: Plan) -> None:
        """After each planning step, before the arm moves (`plan.chosen` None: the trial ends no_grasp)."""

    def on_attempt(self, view: CycleView, attempt: Attempt) -> None: ...

    def on_push(self, view: CycleView, push: PushAttempt) -> None:
        """When a push ends (`[policy] push`): pushes are not grasp attempts and come only here."""

    def on_summary(self, view: CycleView, summary: dict[str, Any]) -> None:
        """After each attempt and at the end of each trial (`summary["done"]`)."""

    def on_run_end(self, view: CycleView, totals: dict[str, Any]) -> None: ...


Transitioned = Callable[[str, str, str], None]


class MachineBridge:
    """A python-statemachine listener: hands each transition (event, source, target) to `forward`."""

    def __init__(self, forward: Transitioned):
        # not named `on_transition`: python-statemachine would take an attribute of that name as a callback
        self._forward = forward

    def after_transition(self, event: str, source: Any, target: Any) -> None:
        self._forward(str(event), source.id, target.id)
