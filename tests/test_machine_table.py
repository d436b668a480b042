"""Every (state, event) pair of the pick cycle: the allowed ones go where the table says, the others
are refused without changing anything."""

from __future__ import annotations

import itertools

import pytest
from statemachine.exceptions import TransitionNotAllowed

from controller.cycle.machine import PickCycle

STATES = [s.id for s in PickCycle.states]
EVENTS = [e.id for e in PickCycle.events]

# How to reach each state from idle with facts that keep every guard false.
PATHS = {
    "idle": [],
    "observe": ["start"],
    "plan": ["start", "observed"],
    "approach": ["start", "observed", "planned"],
    "close": ["start", "observed", "planned", "reached"],
    "lift": ["start", "observed", "planned", "reached", "closed"],
    "verify": ["start", "observed", "planned", "reached", "closed", "lifted"],
    "place": ["start", "observed", "planned", "reached", "closed", "lifted", "verified_ok"],
    "reset": ["start", "observed", "planned", "collided"],
    "push": ["start", "observed", "push_planned"],
    "paused": ["start", "pause"],
    "fault": ["start", "failed"],
    "done": ["stop"],
}

IN_ATTEMPT = ("approach", "close", "lift", "verify")  # a grasp is in flight here
HELD = ("approach", "close", "lift", "verify", "place", "reset", "push", "fault")  # requests are held here
WORKING = ("idle", "observe", "plan", "approach", "close", "lift", "verify", "place", "reset", "push")

# (state, event) -> next state, every guard false (objects left, budget left, no request pending).
ALLOWED = {
    ("idle", "start"): "observe",
    ("observe", "observed"): "plan",
    ("plan", "planned"): "approach",
    ("plan", "no_grasp"): "done",
    ("plan", "push_planned"): "push",   # may_push: no push made yet
    ("push", "pushed"): "reset",
    ("approach", "reached"): "close",
    ("approach", "collided"): "reset",
    ("close", "closed"): "lift",
    ("lift", "lifted"): "verify",
    ("verify", "verified_ok"): "place",
    ("verify", "verified_empty"): "reset",
    ("place", "placed"): "observe",
    ("reset", "reset_done"): "observe",
    ("fault", "recover"): "reset",
    ("paused", "resume"): "observe",
    ("paused", "pause"): "paused",
}
for _s in WORKING:
    ALLOWED[(_s, "timed_out")] = "fault"
    ALLOWED[(_s, "failed")] = "fault"
for _s in ("idle", "observe", "plan"):
    ALLOWED[(_s, "pause")] = "paused"
for _s in ("idle", "observe", "plan", "paused"):
    ALLOWED[(_s, "stop")] = "done"
for _s in HELD:
    ALLOWED[(_s, "pause")] = _s
    ALLOWED[(_s, "resume")] = _s
    ALLOWED[(_s, "stop")] = _s

DATA = {"observed": {"objects_left": 5}}


def machine_in(state: str, **kwargs) -> PickCycle:
    m = PickCycle(budget=kwargs.pop("budget", 100), **kwargs)
    for event in PATHS[state]:
        m.send(event, **DATA.get(event, {}))
    assert m.state == state
    return m


def test_the_table_covers_every_event_and_state():
    assert set(STATES) == set(PATHS)
    assert {e for _, e in ALLOWED} == set(EVENTS)


def test_the_declared_safe_points_are_where_a_stop_acts_at_once():
    at_once = {s for s in STATES if ALLOWED.get((s, "stop")) == "done"}
    assert PickCycle.SAFE_POINTS == at_once | {"done"}
    assert not PickCycle.SAFE_POINTS & set(HELD)


@pytest.mark.parametrize(("state", "event"), sorted(ALLOWED), ids=lambda x: x)
def test_allowed_transition(state, event):
    m = machine_in(state)
    m.send(event, **DATA.get(event, {}))
    assert m.state == ALLOWED[(state, event)]


DISALLOWED = sorted(set(itertools.product(STATES, EVENTS)) - set(ALLOWED))


@pytest.mark.parametrize(("state", "event"), DISALLOWED, ids=lambda x: x)
def test_disallowed_transition_is_refused_without_change(state, event):
    m = machine_in(state)
    def snapshot():
        return (m.state, m.attempts, m.pushes, m.consecutive_pushes, m.consecutive_failures, m.consecutive_faults, m.fault_reason, m.attempt,
                m.finished, m.pause_requested, m.end_requested)

    before = snapshot()
    with pytest.raises(TransitionNotAllowed):
        m.send(event, **DATA.get(event, {}))
    assert snapshot() == before


# ----------------------------------------------------------------- the guards


def test_observed_with_an_empty_bin_ends_the_trial():
    m = machine_in("observe")
    m.send("observed", objects_left=0)
    assert (m.state, m.end_reason) == ("done", "bin_clear")


def test_no_grasp_ends_the_trial():
    m = machine_in("plan")
    m.send("no_grasp")
    assert (m.state, m.end_reason) == ("done", "no_grasp")


@pytest.mark.parametrize("last", ["placed", "reset_done"])
def test_spent_budget_ends_the_trial(last):
    m = machine_in("place" if last == "placed" else "reset", budget=1)
    m.send(last)
    assert (m.state, m.end_reason) == ("done", "budget_spent")


@pytest.mark.parametrize("k", [1, 2, 3])
def test_k_consecutive_failures_end_the_trial(k):
    m = PickCycle(budget=100, consecutive_failures_limit=k)
    m.send("start")
    for i in range(k):
        assert m.state == "observe"
        for e in ["observed", "planned", "reached", "closed", "lifted", "verified_empty", "reset_done"]:
            m.send(e, **DATA.get(e, {}))
    assert (m.state, m.end_reason, m.consecutive_failures) == ("done", "consecutive_failures", k)


def test_a_success_resets_the_failure_count():
    m = PickCycle(budget=100, consecutive_failures_limit=2)
    fail = ["observed", "planned", "collided", "reset_done"]
    win = ["observed", "planned", "reached", "closed", "lifted", "verified_ok", "placed"]
    m.send("start")
    for e in fail + win + fail:
        m.send(e, **DATA.get(e, {}))
    assert m.state == "observe" and m.consecutive_failures == 1


@pytest.mark.parametrize("last", ["placed", "reset_done"])
def test_held_pause_is_taken_when_the_attempt_ends(last):
    state = "place" if last == "placed" else "reset"
    m = machine_in(state)
    m.send("pause")
    assert m.state == state and m.pause_requested
    m.send(last)
    assert m.state == "paused" and not m.pause_requested


def test_resume_cancels_a_held_pause():
    m = machine_in("lift")
    m.send("pause")
    m.send("resume")
    for e in ["lifted", "verified_ok", "placed"]:
        m.send(e)
    assert m.state == "observe"


@pytest.mark.parametrize("state", HELD)
def test_held_stop_ends_the_trial_at_the_next_safe_point(state):
    m = machine_in(state)
    m.send("stop")
    assert m.state == state and m.end_requested == "stopped"
    finish = {"approach": ["reached", "closed", "lifted", "verified_ok", "placed"],
              "close": ["closed", "lifted", "verified_ok", "placed"], "lift": ["lifted", "verified_ok", "placed"],
              "verify": ["verified_ok", "placed"], "place": ["placed"], "reset": ["reset_done"],
              "push": ["pushed", "reset_done"], "fault": ["recover", "reset_done"]}[state]
    for e in finish:
        m.send(e)
    assert (m.state, m.end_reason) == ("done", "stopped")


def test_faults_in_a_row_stop_the_recovery():
    m = PickCycle(budget=100, consecutive_faults_limit=2)
    m.send("start")
    m.send("failed", error="boom")
    m.send("recover")
    assert m.state == "reset"
    m.send("timed_out", error="slow")
    m.send("recover")
    assert (m.state, m.end_reason, m.consecutive_faults) == ("done", "faults", 2)


@pytest.mark.parametrize("state", IN_ATTEMPT)
@pytest.mark.parametrize(("event", "outcome"), [("timed_out", "timeout"), ("failed", "error")])
def test_a_fault_inside_an_attempt_ends_it_with_its_outcome(state, event, outcome):
    m = machine_in(state)
    m.send(event, error="x")
    assert m.state == "fault" and m.attempt is None
    assert m.finished.outcome.value == outcome and m.consecutive_failures == 1


def test_dropped_is_told_from_empty_by_what_the_close_felt():
    m = machine_in("close")
    m.send("closed", has_object=True)
    m.send("lifted")
    m.send("verified_empty")
    assert m.finished.outcome.value == "dropped"
    m2 = machine_in("close")
    m2.send("closed", has_object=False)
    m2.send("lifted")
    m2.send("verified_empty")
    assert m2.finished.outcome.value == "empty"


def test_two_grasps_are_never_in_flight():
    m = machine_in("approach")
    with pytest.raises(RuntimeError):
        m._begin_attempt()


# ----------------------------------------------------------------- pushes

PUSH_ROUND = ["observed", "push_planned", "pushed", "reset_done"]


def test_a_push_is_numbered_apart_and_spends_no_grasp_budget():
    m = PickCycle(budget=1, consecutive_failures_limit=1, push_offset=4, attempt_offset=10)
    m.send("start")
    m.send("observed", objects_left=5)
    m.send("push_planned", push="P", t_c_s=0.25)
    assert (m.push_number, m.attempt_number, m.attempts, m.pushes) == (5, None, 0, 1)
    m.send("pushed", duration_s=3.0, outcome="no_move")
    finished = m.take_finished()
    assert (finished.kind, finished.number, finished.outcome.value, finished.t_c_s, finished.t_e_s) == (
        "push", 5, "no_move", 0.25, 3.0)
    m.send("reset_done")   # a push neither spends the budget of one grasp nor counts as a failure
    assert (m.state, m.consecutive_failures) == ("observe", 0)


@pytest.mark.parametrize("limit", [1, 2, 3])
def test_pushes_with_no_grasp_between_stop_at_the_limit(limit):
    m = PickCycle(budget=100, consecutive_pushes_limit=limit)
    m.send("start")
    for _ in range(limit):
        for e in PUSH_ROUND:
            m.send(e, **DATA.get(e, {}))
    m.send("observed", objects_left=5)
    assert not m.may_push()
    with pytest.raises(TransitionNotAllowed):
        m.send("push_planned")
    m.send("planned")   # a grasp attempt begins: pushes may follow again
    assert m.may_push() and m.consecutive_pushes == 0


def test_a_fault_in_a_push_ends_it_with_the_push_outcomes():
    m = machine_in("push")
    m.send("timed_out", error="arm silent")
    finished = m.take_finished()
    assert (m.state, finished.kind, finished.outcome.value) == ("fault", "push", "timeout")
    assert m.consecutive_faults == 1 and m.consecutive_failures == 0


def test_a_stop_during_a_push_is_held_until_it_ends():
    m = machine_in("push")
    m.send("stop")
    assert m.state == "push"
    m.send("pushed", outcome="moved")
    m.send("reset_done")
    assert (m.state, m.end_reason) == ("done", "stopped")
