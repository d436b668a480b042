"""Every outcome path of the cycle, end to end through the runner with the scripted adapters."""

from __future__ import annotations

import pytest

from adapters.scripted import FAULT_STATES
from tests.conftest import Trace, run_scripted

ONE_OBJECT = {"task": {"num_objects": 1, "attempts": 10}}
GRASP = ["plan", "approach", "close", "lift", "verify"]   # what follows an observe


def test_success_clears_a_one_object_bin():
    trace, runner, totals = run_scripted(**ONE_OBJECT)
    assert trace.states == ["observe", *GRASP, "place", "observe", "done"]
    assert trace.transitions[:2] == [("start", "idle", "observe"), ("observed", "observe", "plan")]
    assert [a["outcome"] for a in trace.attempts] == ["success"]
    assert runner.scoreboard.summaries[-1]["reason"] == "bin_clear"
    assert totals["declutter_rate"] == 1.0


@pytest.mark.parametrize(("outcome", "path"), [
    ("empty", ["plan", "approach", "close", "lift", "verify", "reset", "observe"]),
    ("dropped", ["plan", "approach", "close", "lift", "verify", "reset", "observe"]),
    ("collision", ["plan", "approach", "reset", "observe"]),
])
def test_failed_attempt_paths(outcome, path):
    trace, runner, _ = run_scripted(world={"script": [outcome, "success"]}, **ONE_OBJECT)
    assert trace.states == ["observe", *path, *GRASP, "place", "observe", "done"]
    assert [a["outcome"] for a in trace.attempts] == [outcome, "success"]
    assert trace.attempts[0]["success"] is False


@pytest.mark.parametrize("state", FAULT_STATES)
@pytest.mark.parametrize("kind", ["timeout", "error"])
def test_a_fault_in_any_state_is_recovered_through_reset(state, kind):
    sections = dict(
        # a hung call keeps the adapter worker busy: the bound is long enough for the recovery's
        # own call, queued behind the hung one, to finish within it
        world={"script": [f"{kind}:{state}", "success"], "hang_s": 0.3},
        cycle={"timeouts": {state: 0.2}},
        **ONE_OBJECT,
    )
    trace, runner, _ = run_scripted(**sections)
    event = "timed_out" if kind == "timeout" else "failed"
    assert (event, state, "fault") in trace.transitions
    i = trace.transitions.index((event, state, "fault"))
    assert trace.transitions[i + 1] == ("recover", "fault", "reset")
    assert runner.scoreboard.summaries[-1]["reason"] == "bin_clear"          # recovered and finished the job
    outcomes = [a["outcome"] for a in trace.attempts]
    if state in ("approach", "close", "lift", "verify"):
        assert outcomes[0] == kind and trace.attempts[0]["fault"].startswith(kind)
    assert outcomes[-1] == "success"


@pytest.mark.parametrize("entry", ["error", "timeout"])
def test_a_fault_in_the_policy_is_recovered(entry):
    trace, _, _ = run_scripted(policy={"script": [entry, "grasp"], "hang_s": 0.3},
                               cycle={"timeouts": {"plan": 0.05}}, **ONE_OBJECT)
    assert ("failed" if entry == "error" else "timed_out", "plan", "fault") in trace.transitions
    assert trace.attempts[-1]["outcome"] == "success"


def test_faults_in_a_row_stop_the_trial():
    trace, runner, _ = run_scripted(world={"script": ["error:observe"]}, cycle={"consecutive_faults_limit": 3})
    assert trace.events.count("failed") == 3
    assert runner.scoreboard.summaries[-1]["reason"] == "faults" and trace.states[-1] == "done"


def test_k_consecutive_failures_end_the_trial():
    trace, runner, _ = run_scripted(world={"script": ["empty"]}, policy={"fixed": False})
    assert [a["outcome"] for a in trace.attempts] == ["empty", "empty"]
    assert runner.scoreboard.summaries[-1]["reason"] == "consecutive_failures"


def test_the_attempt_budget_ends_the_trial():
    trace, runner, _ = run_scripted(task={"attempts": 3, "num_objects": 10})
    assert len(trace.attempts) == 3 and runner.scoreboard.summaries[-1]["reason"] == "budget_spent"


def test_failure_memory_never_retries_the_grasp_that_just_failed():
    trace, runner, _ = run_scripted(world={"script": ["empty"]}, policy={"fixed": True, "candidates": 3},
                                    cycle={"consecutive_failures_limit": 10})
    ranks = [a["grasp"]["rank"] for a in trace.attempts]
    assert ranks == [0, 1, 2]                       # the same ranking each time; each failure skipped
    assert runner.scoreboard.summaries[-1]["reason"] == "no_grasp"


def test_a_success_clears_the_failure_memory():
    trace, _, _ = run_scripted(world={"script": ["empty", "success"]}, policy={"fixed": True},
                               task={"num_objects": 2, "attempts": 4})
    assert [a["grasp"]["rank"] for a in trace.attempts] == [0, 1, 0, 1]


def test_no_grasp_ends_the_trial():
    trace, runner, _ = run_scripted(policy={"script": ["none"]})
    assert trace.states == ["observe", "plan", "done"] and runner.scoreboard.summaries[-1]["reason"] == "no_grasp"


def test_trials_run_on_new_scenes_with_their_own_seeds():
    trace, runner, totals = run_scripted(trials=3, task={"num_objects": 1})
    assert [s["scene_seed"] for s in runner.scoreboard.summaries] == [0, 1, 2]
    assert [a["attempt"] for a in trace.attempts] == [1, 2, 3]     # numbered across the run
    assert totals["trials"] == 3 and totals["objects_placed"] == 3


# ----------------------------------------------------------------- requests at safe points only


def test_pause_requested_mid_grasp_waits_for_the_attempt_to_end():
    trace = Trace(on_enter={
        "close": lambda q: q.put("pause"),
        "paused": lambda q: q.put("resume"),
    })
    run_scripted(trace=trace, **ONE_OBJECT)
    states = trace.moves
    assert states[: states.index("paused") + 1] == ["observe", *GRASP, "place", "paused"]
    assert states[states.index("paused") + 1] == "observe"
    held = [(e, s) for e, s, t in trace.transitions if e == "pause"]
    assert held and all(s == t for e, s, t in trace.transitions if e == "pause" and s != "observe")


def test_pause_in_a_safe_state_acts_at_once():
    trace = Trace(on_enter={"plan": lambda q: q.put("pause"), "paused": lambda q: q.put("resume")})
    run_scripted(trace=trace, **ONE_OBJECT)
    assert trace.states[:4] == ["observe", "plan", "paused", "observe"]


def test_stop_mid_grasp_finishes_the_attempt_then_stops_the_run():
    trace = Trace(on_enter={"lift": lambda q: q.put("stop")})
    _, runner, _ = run_scripted(trials=5, trace=trace, task={"num_objects": 5})
    assert [a["outcome"] for a in trace.attempts] == ["success"]
    assert trace.states[-2:] == ["place", "done"]
    assert runner.scoreboard.summaries[-1]["reason"] == "stopped" and len(runner.scoreboard.summaries) == 1


def test_stop_while_paused():
    trace = Trace(on_enter={"plan": lambda q: q.put("pause"), "paused": lambda q: q.put("stop")})
    _, runner, _ = run_scripted(trace=trace)
    assert trace.states == ["observe", "plan", "paused", "done"] and runner.scoreboard.summaries[-1]["reason"] == "stopped"


def test_reset_request_starts_a_new_trial():
    trace = Trace(on_enter={"lift": lambda q: q.put("reset")})
    _, runner, _ = run_scripted(trials=1, trace=trace, task={"num_objects": 3})
    assert [s["reason"] for s in runner.scoreboard.summaries] == ["reset", "bin_clear"]


def test_gripper_swap_is_queued_until_the_next_observe():
    trace = Trace(on_enter={"close": lambda q: q.put("gripper", name="omni2")})
    run_scripted(trace=trace, task={"num_objects": 2})
    assert [a["gripper"] for a in trace.attempts] == ["omni4", "omni2"]
    first_omni2 = next(i for i, (_, g) in enumerate(trace.grippers) if g == "omni2")
    assert trace.transitions[first_omni2][1] == "observe"   # applied in observe, never inside a grasp


def test_a_bad_gripper_swap_is_refused_and_the_cycle_goes_on():
    trace = Trace(on_enter={"close": lambda q: q.put("gripper", name="claw")})
    _, runner, _ = run_scripted(trace=trace, task={"num_objects": 2})
    assert {a["gripper"] for a in trace.attempts} == {"omni4"} and runner.scoreboard.summaries[-1]["reason"] == "bin_clear"


def test_policy_swap_is_queued_until_the_next_observe():
    trace = Trace(on_enter={"approach": lambda q: q.put("policy", name="random")})
    _, runner, _ = run_scripted(trace=trace, task={"num_objects": 2})
    assert runner.cfg.policy.type == "random"
    assert [a["policy"] for a in trace.attempts] == ["scripted", "random"]   # the attempt in flight kept its policy
