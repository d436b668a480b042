"""Random event sequences against the pick cycle: the invariants hold whatever the runner reports."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from statemachine.exceptions import TransitionNotAllowed

from controller.cycle.machine import PickCycle

IN_ATTEMPT = ("approach", "close", "lift", "verify")  # a grasp is in flight here
IN_PUSH = ("push",)                                   # a push is in flight here

EVENTS = [e.id for e in PickCycle.events]

# The facts a runner would report in each state if everything went well from there on.
NATURAL = {
    "idle": "start", "observe": "observed", "plan": "planned", "approach": "reached", "close": "closed",
    "lift": "lifted", "verify": "verified_ok", "place": "placed", "reset": "reset_done", "fault": "recover",
    "paused": "stop", "push": "pushed",
}

event_data = st.fixed_dictionaries({}, optional={
    "objects_left": st.integers(0, 3),
    "duration_s": st.floats(0, 20, allow_nan=False),
    "has_object": st.booleans(),
    "outcome": st.sampled_from(["moved", "no_move", "collision"]),
})
steps = st.lists(st.tuples(st.sampled_from(EVENTS), event_data), max_size=80)
limits = st.tuples(st.integers(1, 6), st.integers(1, 4), st.integers(1, 4), st.integers(1, 3))


def check_invariants(m: PickCycle, finished: list) -> None:
    """`finished`: every attempt and push the machine has ended so far (take_finished after each event)."""
    grasps = [f for f in finished if f.kind == "grasp"]
    pushes = [f for f in finished if f.kind == "push"]
    assert m.in_flight == (m.state in IN_ATTEMPT + IN_PUSH), "something is in flight exactly inside an attempt or a push"
    assert m.attempts == len(grasps) + (m.state in IN_ATTEMPT), "every attempt begun ends exactly once"
    assert m.pushes == len(pushes) + (m.state in IN_PUSH), "every push begun ends exactly once"
    assert [f.number for f in grasps] == list(range(1, len(grasps) + 1))
    assert [f.number for f in pushes] == list(range(1, len(pushes) + 1)), "pushes have numbers of their own"
    assert m.consecutive_pushes <= m.consecutive_pushes_limit
    tail = 0
    for f in reversed(grasps):
        if f.success:
            break
        tail += 1
    assert m.consecutive_failures == tail, "the failures in a row are the finished attempts' own"
    assert m.attempts <= m.budget
    assert m.consecutive_failures <= m.consecutive_failures_limit
    assert m.consecutive_faults <= m.consecutive_faults_limit
    assert (m.state == "done") == (m.end_reason is not None)


@settings(max_examples=300, deadline=None)
@given(steps, limits)
def test_invariants_hold_under_any_event_sequence(sequence, lims):
    drive(sequence, lims, check=True)


def drive(sequence, lims, check: bool = False) -> PickCycle:
    """A machine after `sequence`; refused events must leave the state as it was."""
    budget, k, r, q = lims
    m = PickCycle(budget=budget, consecutive_failures_limit=k, consecutive_faults_limit=r, consecutive_pushes_limit=q)
    m.finished_log = []
    for event, data in sequence:
        before = m.state
        try:
            m.send(event, **data)
        except TransitionNotAllowed:
            assert m.state == before
        _collect(m)
        if check:
            check_invariants(m, m.finished_log)
    return m


def _collect(m: PickCycle) -> None:
    done = m.take_finished()
    if done is not None:
        m.finished_log.append(done)


@settings(max_examples=300, deadline=None)
@given(steps, limits)
def test_stop_always_reaches_done(sequence, lims):
    m = drive(sequence, lims)
    if m.state == "done":
        return
    m.send("stop")
    # A stopped cycle finishes the attempt in flight, recovers if it must, and ends; within one cycle.
    for _ in range(12):
        if m.state == "done":
            break
        m.send(NATURAL[m.state], objects_left=1)
        _collect(m)
        check_invariants(m, m.finished_log)
    assert m.state == "done"
    assert m.end_reason in ("stopped", "faults")
    assert not m.in_flight
