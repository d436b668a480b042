"""The pick cycle, declared: states, the facts (events) that move it, and the guards that end a trial.

One machine runs one trial. It imports nothing of the bus, the adapters or torch: the runner
performs each state's work and reports what happened as an event; listeners watch the transitions.

    idle -start-> observe -observed-> plan -planned-> approach -reached-> close -closed-> lift
      -lifted-> verify -verified_ok-> place -placed-> observe ...
    collided / verified_empty -> reset -reset_done-> observe ...
    plan -push_planned-> push -pushed-> reset -reset_done-> observe ...   (`[policy] push`)
    timed_out / failed (any working state) -> fault -recover-> reset | done

A push is not a grasp attempt: it has its own numbers and tally, spends none of the trial's grasp
budget and breaks no run of failures; `consecutive_pushes_limit` pushes without a grasp between them
is as many as the plan step may make.

Safe points are idle, observe, plan and paused: a `pause` or `stop` there acts at once. Anywhere
else (nothing is ever interrupted between approach and the end of the attempt) the request is
recorded and honoured when the cycle next comes back towards observe, i.e. after place or reset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from statemachine import State, StateMachine

from adapters.core.values import Outcome, PushOutcome
from controller.config.compose import TaskConfig
from controller.config.cycle import CycleConfig

_DEFAULTS = {k: CycleConfig.model_fields[k].default
             for k in ("consecutive_failures_limit", "consecutive_faults_limit", "consecutive_pushes_limit")}
_DEFAULT_BUDGET = TaskConfig.model_fields["attempts"].default

@dataclass
class AttemptInFlight:
    number: int                 # 1-based within the trial
    grasp: Any
    t_c_s: float
    t_e_s: float = 0.0
    closed_on_something: bool = False
    kind: str = "grasp"         # or "push": then `grasp` is the push and `number` counts pushes


@dataclass(frozen=True)
class FinishedAttempt:
    number: int
    grasp: Any
    outcome: Outcome | PushOutcome
    t_c_s: float
    t_e_s: float
    fault: str | None = None    # the fault that ended it (timeout, error)
    kind: str = "grasp"

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS


def _held(*states: State, on: str):
    """A request taken note of without leaving the state (honoured at the next safe point)."""
    transitions = states[0].to.itself(internal=True, on=on)
    for state in states[1:]:
        transitions = transitions | state.to.itself(internal=True, on=on)
    return transitions


class PickCycle(StateMachine):
    idle = State(initial=True)
    observe = State()
    plan = State()
    approach = State()
    close = State()
    lift = State()
    verify = State()
    place = State()
    reset = State()
    push = State()
    paused = State()
    fault = State()
    done = State(final=True)

    #: where a `pause` or `stop` acts at once (or has nothing left to wait for); in every other state
    #: the machine holds the request until the attempt in flight ends (the `_held` transitions below)
    SAFE_POINTS = frozenset({"idle", "observe", "plan", "paused", "done"})

    start = idle.to(observe)
    observed = observe.to(done, cond="bin_clear", on="_end_bin_clear") | observe.to(plan)
    planned = plan.to(approach, on="_begin_attempt")
    no_grasp = plan.to(done, on="_end_no_grasp")
    push_planned = plan.to(push, cond="may_push", on="_begin_push")
    pushed = push.to(reset, on="_pushed")
    reached = approach.to(close, on="_moved")
    collided = approach.to(reset, on="_collided")
    closed = close.to(lift, on="_closed")
    lifted = lift.to(verify, on="_moved")
    verified_ok = verify.to(place, on="_verified_ok")
    verified_empty = verify.to(reset, on="_verified_empty")
    placed = (
        place.to(done, cond="trial_over", on="_end_trial_over")
        | place.to(paused, cond="pause_requested", on="_pause_taken")
        | place.to(observe)
    )
    reset_done = (
        reset.to(done, cond="trial_over", on="_end_trial_over")
        | reset.to(paused, cond="pause_requested", on="_pause_taken")
        | reset.to(observe)
    )
    timed_out = fault.from_(idle, observe, plan, approach, close, lift, verify, place, reset, push, on="_timed_out")
    failed = fault.from_(idle, observe, plan, approach, close, lift, verify, place, reset, push, on="_failed")
    recover = fault.to(done, cond="faults_exhausted", on="_end_faults") | fault.to(reset)
    pause = (
        paused.from_(idle, observe, plan)
        | _held(approach, close, lift, verify, place, reset, push, fault, on="_request_pause")
        | paused.to.itself(internal=True)
    )
    resume = paused.to(observe) | _held(approach, close, lift, verify, place, reset, push, fault, on="_cancel_pause")
    stop = (
        done.from_(idle, observe, plan, paused, on="_end_stopped")
        | _held(approach, close, lift, verify, place, reset, push, fault, on="_request_stop")
    )

    def __init__(self, *, trial: int = 1, budget: int = _DEFAULT_BUDGET,
                 consecutive_failures_limit: int = _DEFAULTS["consecutive_failures_limit"],
                 consecutive_faults_limit: int = _DEFAULTS["consecutive_faults_limit"],
                 consecutive_pushes_limit: int = _DEFAULTS["consecutive_pushes_limit"], attempt_offset: int = 0,
                 push_offset: int = 0, listeners: list[Any] | None = None, **kwargs: Any):
        """The limits default to the config's own defaults ([task] attempts, [cycle]): one default per key."""
        self.trial = trial
        self.budget = budget
        self.consecutive_failures_limit = consecutive_failures_limit
        self.consecutive_faults_limit = consecutive_faults_limit
        self.consecutive_pushes_limit = consecutive_pushes_limit
        self.attempt_offset = attempt_offset  # attempt numbers run on across the trials of a run
        self.push_offset = push_offset        # and so do push numbers, a sequence of their own
        self.attempts = 0
        self.pushes = 0
        self.consecutive_pushes = 0           # pushes since the last grasp attempt began
        self.consecutive_failures = 0
        self.consecutive_faults = 0
        self.fault_reason: str | None = None
        self.attempt: AttemptInFlight | None = None
        self.finished: FinishedAttempt | None = None   # the outbox of the transition that ended an attempt
        self.pause_requested = False
        self.end_requested: str | None = None          # "stopped", "reset", ...
        self.end_reason: str | None = None
        super().__init__(listeners=listeners, **kwargs)

    # ------------------------------------------------------------ derived
    @property
    def state(self) -> str:
        return self.current_state_value  # the value is the id; far cheaper than current_state

    @property
    def is_done(self) -> bool:
        return self.current_state_value == "done"

    @property
    def in_flight(self) -> bool:
        return self.attempt is not None

    @property
    def attempt_number(self) -> int | None:
        """The grasp attempt in flight (or just ended); None while a push is."""
        latest = self.attempt or self.finished
        return latest.number if latest is not None and latest.kind == "grasp" else None

    @property
    def push_number(self) -> int | None:
        """The push in flight (or just ended); None otherwise."""
        latest = self.attempt or self.finished
        return latest.number if latest is not None and latest.kind == "push" else None

    # ------------------------------------------------------------ guards
    def bin_clear(self, objects_left: int | None = None) -> bool:
        return objects_left == 0

    def trial_over(self) -> bool:
        return self._over_reason() is not None

    def may_push(self) -> bool:
        """Whether the plan step may push now: fewer than `consecutive_pushes_limit` pushes since the
        last grasp attempt began (so that a trial of pushes that help nothing ends)."""
        return self.consecutive_pushes < self.consecutive_pushes_limit

    def faults_exhausted(self) -> bool:
        return self.consecutive_faults >= self.consecutive_faults_limit

    def _over_reason(self) -> str | None:
        if self.end_requested:
            return self.end_requested
        if self.attempts >= self.budget:
            return "budget_spent"
        if self.consecutive_failures >= self.consecutive_failures_limit:
            # failures that were all faults (every attempt raised or overran) end the trial on faults,
            # whichever limit they reached first: a run whose adapters fail is not one that grasped badly
            return "faults" if self.consecutive_faults >= self.consecutive_failures else "consecutive_failures"
        return None

    def take_finished(self) -> FinishedAttempt | None:
        """The attempt the last transition ended, once; None when it ended none."""
        finished, self.finished = self.finished, None
        return finished

    # ------------------------------------------------------------ actions
    def _begin_attempt(self, grasp: Any = None, t_c_s: float = 0.0) -> None:
        if self.attempt is not None:
            raise RuntimeError("a grasp is already in flight")
        self.attempts += 1
        self.consecutive_pushes = 0
        self.attempt = AttemptInFlight(self.attempt_offset + self.attempts, grasp, t_c_s)

    def _begin_push(self, push: Any = None, t_c_s: float = 0.0) -> None:
        if self.attempt is not None:
            raise RuntimeError("an attempt is already in flight")
        self.pushes += 1
        self.consecutive_pushes += 1
        self.attempt = AttemptInFlight(self.push_offset + self.pushes, push, t_c_s, kind="push")

    def _pushed(self, duration_s: float = 0.0, outcome: PushOutcome = PushOutcome.MOVED) -> None:
        self.attempt.t_e_s += duration_s
        self._finish(PushOutcome(outcome))

    def _moved(self, duration_s: float = 0.0) -> None:
        self.attempt.t_e_s += duration_s

    def _closed(self, duration_s: float = 0.0, has_object: bool = False) -> None:
        self.attempt.t_e_s += duration_s
        self.attempt.closed_on_something = has_object

    def _collided(self, duration_s: float = 0.0) -> None:
        self.attempt.t_e_s += duration_s
        self._finish(Outcome.COLLISION)

    def _verified_ok(self) -> None:
        self._finish(Outcome.SUCCESS)

    def _verified_empty(self) -> None:
        outcome = Outcome.DROPPED if self.attempt.closed_on_something else Outcome.EMPTY
        self._finish(outcome)

    def _timed_out(self, error: Any = None) -> None:
        self._fault("timeout", error, Outcome.TIMEOUT)

    def _failed(self, error: Any = None) -> None:
        self._fault("error", error, Outcome.ERROR)

    def _fault(self, kind: str, error: Any, outcome: Outcome) -> None:
        self.consecutive_faults += 1
        self.fault_reason = f"{kind} in {self.state}: {error}" if error is not None else f"{kind} in {self.state}"
        if self.attempt is not None:
            if self.attempt.kind == "push":
                outcome = PushOutcome(outcome.value)
            self._finish(outcome, self.fault_reason)

    def _finish(self, outcome: Outcome | PushOutcome, fault: str | None = None) -> None:
        a = self.attempt
        self.attempt = None
        if a.kind == "grasp":   # a push neither is a grasp's success nor breaks a run of failures
            if outcome is Outcome.SUCCESS:
                self.consecutive_failures = 0
            else:
                self.consecutive_failures += 1
        if outcome.value not in (Outcome.TIMEOUT.value, Outcome.ERROR.value):
            self.consecutive_faults = 0
        self.finished = FinishedAttempt(a.number, a.grasp, outcome, a.t_c_s, a.t_e_s, fault, a.kind)

    def _request_pause(self) -> None:
        self.pause_requested = True

    def _cancel_pause(self) -> None:
        self.pause_requested = False

    def _pause_taken(self) -> None:
        self.pause_requested = False

    def _request_stop(self, reason: str = "stopped") -> None:
        self.end_requested = self.end_requested or reason

    def _end_stopped(self, reason: str = "stopped") -> None:
        self.end_reason = reason

    def _end_bin_clear(self) -> None:
        self.end_reason = "bin_clear"

    def _end_no_grasp(self) -> None:
        self.end_reason = "no_grasp"

    def _end_trial_over(self) -> None:
        self.end_reason = self._over_reason()

    def _end_faults(self) -> None:
        self.end_reason = "faults"

