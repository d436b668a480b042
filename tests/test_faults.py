"""Faults told truthfully (issue 13, item 6): a run whose trial ended on faults exits 1 naming the last
fault; timeout messages name the adapter call and its state; a call queued behind a hung one is not a
fault of its own."""

from __future__ import annotations

import json
import threading
import time

import pytest

from adapters.core.errors import AdapterTimeout, RunFailure
from controller.cycle.bounded import BoundedCaller
from tests.conftest import run_scripted, scripted_config
from tests.test_cli import SCRIPTED, graspcell

ONE_OBJECT = {"task": {"num_objects": 1, "attempts": 10}}


# ----------------------------------------------------------------- exit codes


def test_a_run_whose_trial_ended_on_faults_exits_1_naming_the_last_fault(tmp_path):
    out = tmp_path / "faulted"
    r = graspcell("run", *SCRIPTED, "--set", 'world.script=["error:observe"]',
                  "--set", "cycle.consecutive_faults_limit=2", "--trials", "1", "--out", str(out),
                  "--log-level", "error")
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("graspcell run: ") and "faults" in last
    assert "ScriptedWorld.capture" in last and "scripted error in observe" in last   # the last fault, named
    doc = json.loads((out / "results.json").read_text())                            # results still written
    assert [t["reason"] for t in doc["trials"]] == ["faults"]


def test_run_job_writes_its_results_then_raises_when_any_trial_ended_on_faults(tmp_path):
    from controller.jobs.run import run_job

    # trial 1 ends on faults (two in a row), trial 2 recovers from its one fault and clears the bin
    cfg = scripted_config(world={"script": ["error:observe", "error:observe", "success", "error:close", "success"]},
                          cycle={"consecutive_faults_limit": 2}, task={"num_objects": 1, "attempts": 10},
                          log={"level": "error"})
    with pytest.raises(RunFailure) as caught:
        run_job(cfg, trials=2, out=tmp_path / "out", install_signals=False, print_table=lambda _t: None)
    message = str(caught.value)
    assert "\n" not in message and "1 of 2 trials ended on faults" in message
    assert "trial 1" in message and "ScriptedWorld.capture" in message
    doc = json.loads((tmp_path / "out" / "results.json").read_text())
    assert [t["reason"] for t in doc["trials"]] == ["faults", "bin_clear"]
    assert caught.value.totals["trials"] == 2                   # the totals still reach a caller that wants them


def test_an_evaluation_whose_trials_ended_on_faults_writes_its_results_then_fails(tmp_path):
    """A policy whose plan raised in every trial once scored 0% in `reproduce` as if it had missed:
    eval clutter and eval single now fail, naming the last fault, with the results written."""
    from controller.jobs.eval import eval_clutter

    cfg = scripted_config(world={"script": ["error:observe", "error:observe", "success"]},
                          cycle={"consecutive_faults_limit": 2}, task={"num_objects": 1, "attempts": 10, "trials": 2},
                          log={"level": "error"})
    with pytest.raises(RunFailure) as caught:
        eval_clutter(cfg, out=tmp_path / "clutter", seeds=[0, 1], print_table=lambda _t: None)
    message = str(caught.value)
    assert "\n" not in message and "of 4 trials ended on faults" in message and "seed" in message
    assert "ScriptedWorld.capture" in message
    doc = json.loads((tmp_path / "clutter" / "results.json").read_text())
    assert "faults" in [t["reason"] for t in doc["trials"]]
    r = graspcell("eval", "single", *SCRIPTED, "--set", 'world.script=["error:observe"]',
                  "--set", "cycle.consecutive_faults_limit=1", "--attempts-per-object", "1",
                  "--out", str(tmp_path / "single"), "--log-level", "error")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "ended on faults" in r.stderr.strip().splitlines()[-1]
    assert (tmp_path / "single" / "results.json").exists()


def test_a_run_that_recovered_from_its_faults_exits_0(tmp_path):
    r = graspcell("run", *SCRIPTED, "--set", 'world.script=["error:close", "success"]',
                  "--set", "task.num_objects=1", "--trials", "1", "--out", str(tmp_path / "ok"),
                  "--log-level", "error")
    assert r.returncode == 0, r.stderr


# ----------------------------------------------------------------- timeout messages


def test_a_timeout_names_the_adapter_call_and_the_state():
    trace, _, _ = run_scripted(world={"script": ["timeout:approach", "success"], "hang_s": 0.3},
                               cycle={"timeouts": {"approach": 0.2}}, **ONE_OBJECT)
    fault = trace.attempts[0]["fault"]
    assert "ScriptedWorld.approach did not return within 0.2 s (state approach)" in fault, fault
    assert "_in_order" not in fault


def test_a_batch_timeout_names_the_call_of_the_batch_that_overran():
    caller = BoundedCaller()
    release = threading.Event()

    def first():
        return 1

    def second():
        release.wait(5)

    try:
        with pytest.raises(AdapterTimeout, match=r"second did not return within 0.05 s \(state lift\)$"):
            caller.call_all(0.05, [(first,), (second,)], state="lift")
    finally:
        release.set()
        caller.close()


# ----------------------------------------------------------------- one hung call, one fault


def test_a_reset_queued_behind_a_hung_call_is_one_fault():
    # approach hangs 0.5 s past its 0.2 s bound: the fault's reset queues behind it for longer than reset's
    # own 0.2 s bound; with two faults in a row ending the trial, a second fault would end it here
    trace, runner, _ = run_scripted(
        world={"script": ["timeout:approach", "success"], "hang_s": 0.5},
        cycle={"timeouts": {"approach": 0.2, "reset": 0.2}, "consecutive_faults_limit": 2},
        **ONE_OBJECT,
    )
    assert trace.events.count("timed_out") == 1, trace.transitions
    assert [a["outcome"] for a in trace.attempts] == ["timeout", "success"]
    assert runner.scoreboard.summaries[-1]["reason"] == "bin_clear"


def test_a_call_that_never_started_is_cancelled_and_names_what_it_queued_behind():
    caller = BoundedCaller()
    release = threading.Event()
    ran: list[str] = []

    def hang():
        release.wait(5)

    def late():
        ran.append("late")

    try:
        with pytest.raises(AdapterTimeout):
            caller.call(0.02, hang)
        start = time.monotonic()
        with pytest.raises(AdapterTimeout, match=r"late did not start within 0.1 s: queued behind .*hang"):
            caller.call(0.05, late, wait_s=0.1)
        assert time.monotonic() - start >= 0.1                 # it waited its patience, not its own bound
        release.set()
        assert caller.call(1.0, lambda: "next") == "next"
        assert ran == []                                        # the cancelled call never ran late
    finally:
        release.set()
        caller.close()


def test_a_queued_call_gets_its_own_bound_once_it_starts():
    caller = BoundedCaller()
    try:
        with pytest.raises(AdapterTimeout):
            caller.call(0.02, time.sleep, 0.15)                 # overruns by ~0.13 s
        # queued ~0.13 s behind it, then runs 0.05 s: within its own 0.1 s bound counted from its start
        assert caller.call(0.1, lambda: time.sleep(0.05) or "ok", wait_s=1.0) == "ok"
    finally:
        caller.close()
