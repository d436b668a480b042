"""The push through the runner, end to end with the scripted adapters: when it happens (no grasp
passes the bar), what it does (close, push, frame, reset), how it is judged, counted and published."""

from __future__ import annotations

import json

import pytest

from controller.cycle.cell import Cell
from controller.cycle.runner import Runner
from controller.listeners.journal import AttemptJournal
from policies.base import Push, PushRule
from tests.conftest import Trace, scripted_config


class CentrePush(PushRule):
    """Pushes across the middle of the frame each time it is asked."""

    def __init__(self):
        self.asked = 0

    def choose(self, observation):
        self.asked += 1
        u0, v0, u1, v1 = observation.search_region
        return Push((u0 + u1) / 2, (v0 + v1) / 2, 0.0, 0.10, 0.02, reason="test")


class NoPush(PushRule):
    def choose(self, observation):
        return None


def run(rule: PushRule | None, trials: int = 1, listeners=(), **sections):
    cfg = scripted_config(**sections)
    trace = Trace()
    with Cell(cfg) as cell:
        cell.push_rule = rule
        runner = Runner(cell, [trace, *listeners], commands=trace.commands)
        totals = runner.run(trials=trials)
    return trace, runner, totals


ONE = {"task": {"num_objects": 1, "attempts": 5}}


def test_no_grasp_then_a_push_then_the_grasp_that_clears_the_bin():
    rule = CentrePush()
    trace, runner, totals = run(rule, policy={"script": ["none", "grasp"]}, **ONE)
    assert trace.moves == ["observe", "plan", "push", "reset", "observe", "plan", "approach", "close", "lift",
                           "verify", "place", "observe", "done"]
    assert rule.asked == 1
    (push,) = trace.pushes
    assert (push["kind"], push["attempt"], push["outcome"], push["success"], push["grasp"]) == (
        "push", 1, "moved", False, None)
    assert set(push["push"]) >= {"u_px", "v_px", "angle_rad", "length_m"}
    assert push["t_e_s"] == pytest.approx(6.0 + 0.5, abs=1.0)   # the close and the scripted push
    assert [a["kind"] for a in trace.attempts] == ["grasp"] and trace.attempts[0]["attempt"] == 1
    assert totals["attempts"] == 1 and totals["success_rate"] == 1.0   # the push is no grasp attempt
    assert totals["pushes"] == 1 and totals["push_outcomes"] == {"moved": 1}
    assert totals["trials_bin_clear"] == 1 and totals["bin_clear_rate"] == 1.0


def test_mpph_counts_the_time_of_the_pushes():
    _, _, with_push = run(CentrePush(), policy={"script": ["none", "grasp"]}, **ONE)
    _, _, without = run(None, policy={"script": ["grasp"]}, **ONE)
    assert with_push["successes"] == without["successes"] == 1
    assert with_push["mpph"] < without["mpph"]


@pytest.mark.parametrize(("scripted", "outcome"), [("moved", "moved"), ("no_move", "no_move"),
                                                     ("collision", "collision")])
def test_the_push_outcome_is_judged_from_the_frames_and_the_force_stop(scripted, outcome):
    trace, _, _ = run(CentrePush(), policy={"script": ["none", "grasp"]}, world={"push_script": [scripted]}, **ONE)
    assert [p["outcome"] for p in trace.pushes] == [outcome]


@pytest.mark.parametrize("kind", ["timeout", "error"])
def test_a_fault_in_the_push_is_a_push_fault_and_recovered(kind):
    trace, runner, totals = run(CentrePush(), policy={"script": ["none", "grasp"]},
                                world={"push_script": [f"{kind}:push"], "hang_s": 0.3},
                                cycle={"timeouts": {"push": 0.2}}, **ONE)
    event = "timed_out" if kind == "timeout" else "failed"
    assert (event, "push", "fault") in trace.transitions
    assert [p["outcome"] for p in trace.pushes] == [kind]
    assert trace.pushes[0]["fault"].startswith(kind)
    assert totals["attempts"] == 1 and runner.scoreboard.summaries[-1]["reason"] == "bin_clear"


def test_pushes_with_no_grasp_between_end_at_the_limit():
    rule = CentrePush()
    trace, runner, totals = run(rule, policy={"script": ["none"]}, cycle={"consecutive_pushes_limit": 2}, **ONE)
    assert rule.asked == 2 and totals["pushes"] == 2 and totals["attempts"] == 0
    assert runner.scoreboard.summaries[-1]["reason"] == "no_grasp"


def test_a_rule_that_finds_no_push_ends_the_trial_no_grasp():
    trace, runner, _ = run(NoPush(), policy={"script": ["none"]}, **ONE)
    assert trace.moves == ["observe", "plan", "done"] and not trace.pushes
    assert runner.scoreboard.summaries[-1]["reason"] == "no_grasp"


def test_no_push_while_a_grasp_passes_the_bar():
    rule = CentrePush()
    trace, _, _ = run(rule, policy={"script": ["grasp"]}, **ONE)
    assert rule.asked == 0 and not trace.pushes


def test_pushes_are_numbered_apart_across_trials_and_the_state_says_which():
    states = []

    class States(Trace):
        def on_transition(self, view, event, source, target):
            states.append((target, view.attempt, view.push))

    trace, _, totals = run(CentrePush(), trials=2, listeners=[States()], policy={"script": ["none", "grasp"]}, **ONE)
    assert [p["attempt"] for p in trace.pushes] == [1, 2]
    assert [a["attempt"] for a in trace.attempts] == [1, 2]
    in_push = [(a, p) for s, a, p in states if s == "push"]
    assert in_push == [(None, 1), (None, 2)]


def test_the_journal_keeps_pushes_as_attempt_records_of_kind_push(tmp_path):
    journal = AttemptJournal(tmp_path)
    try:
        run(CentrePush(), listeners=[journal], policy={"script": ["none", "grasp"]}, **ONE)
    finally:
        journal.close()
        journal.release()
    rows = [json.loads(line) for line in (tmp_path / "attempts.jsonl").read_text().splitlines()]
    assert [(r["kind"], r["attempt"], r["outcome"]) for r in rows] == [("push", 1, "moved"), ("grasp", 1, "success")]
    from controller.cycle.metrics import totals

    t = totals(rows)
    assert (t["attempts"], t["pushes"], t["successes"]) == (1, 1, 1)


def test_a_world_that_cannot_push_is_refused_when_push_is_on():
    from adapters.core.errors import ConfigError
    from controller.cycle.cell import build_push_rule

    class NoArmForPushes:   # a world with no adapters.base.Pusher
        pass

    with pytest.raises(ConfigError, match="cannot push"):
        build_push_rule(scripted_config(policy={"push": True}), NoArmForPushes())
    assert build_push_rule(scripted_config(policy={"push": False}), NoArmForPushes()) is None


def test_a_push_stopped_by_force_still_says_whether_it_moved_what_it_met():
    trace, _, _ = run(CentrePush(), policy={"script": ["none", "grasp"]}, world={"push_script": ["collision"]}, **ONE)
    assert [(p["outcome"], p["moved"]) for p in trace.pushes] == [("collision", False)]
    trace, _, _ = run(CentrePush(), policy={"script": ["none", "grasp"]}, world={"push_script": ["moved"]}, **ONE)
    assert [(p["outcome"], p["moved"]) for p in trace.pushes] == [("moved", True)]
