"""`graspcell watch`'s table says which trial its summary is of: at a trial's start the state is the
new trial's while the last summary is still the previous trial's."""

from __future__ import annotations

import io

from rich.console import Console

from controller.jobs.watch import CellView, _Table


def _text(view: CellView) -> str:
    table = _Table({view.cell: view}, io.StringIO(), width=260)
    out = io.StringIO()
    Console(file=out, width=260).print(table._render())
    return out.getvalue()


def test_the_previous_trials_summary_is_labelled_so():
    view = CellView("cell0", alive=True)
    view.take({"schema": "graspcell.summary/1", "cell": "cell0", "seq": 9, "trial": 1, "attempts": 7,
               "successes": 5, "success_rate": 5 / 7, "mpph": 300.0, "objects_left": 0, "done": True,
               "reason": "bin_clear"})
    view.take({"schema": "graspcell.state/1", "cell": "cell0", "seq": 40, "trial": 2, "state": "observe",
               "attempt": None, "gripper": "omni4", "policy": "fcn"})
    text = _text(view)
    assert "now: trial" in text and "summary of" in text
    assert "trial 1 (previous)" in text
    view.take({"schema": "graspcell.summary/1", "cell": "cell0", "seq": 10, "trial": 2, "attempts": 1,
               "successes": 1, "success_rate": 1.0, "mpph": 310.0, "objects_left": 9, "done": False, "reason": None})
    assert "trial 2 (this one)" in _text(view)


def _push(seq: int, number: int, outcome: str, trial: int = 1) -> dict:
    return {"schema": "graspcell.attempt/1", "cell": "cell0", "seq": seq, "kind": "push", "attempt": number,
            "trial": trial, "grasp": None, "success": False, "outcome": outcome,
            "push": {"u_px": 320.0, "v_px": 240.0, "angle_rad": 0.0, "length_m": 0.1, "reason": "clutter"}}


def test_pushes_are_shown_apart_from_grasp_attempts():
    view = CellView("cell0", alive=True)
    view.take({"schema": "graspcell.attempt/1", "cell": "cell0", "seq": 1, "attempt": 1, "trial": 1,
               "success": False, "outcome": "empty"})   # no kind: a grasp (a cell from before pushes)
    view.take(_push(2, 1, "moved"))
    view.take(_push(3, 2, "no_move"))
    view.take({"schema": "graspcell.attempt/1", "cell": "cell0", "seq": 4, "kind": "grasp", "attempt": 2,
               "trial": 1, "success": True, "outcome": "success"})
    assert view.outcomes == ["empty", "push:moved", "push:no_move", "success"]
    view.take({"schema": "graspcell.state/1", "cell": "cell0", "seq": 30, "trial": 1, "state": "push",
               "attempt": None, "push": 3, "gripper": "omni4", "policy": "fcn"})
    view.take({"schema": "graspcell.summary/1", "cell": "cell0", "seq": 5, "trial": 1, "attempts": 2,
               "successes": 1, "success_rate": 0.5, "mpph": 200.0, "objects_left": 3, "done": False,
               "reason": None, "pushes": 2})
    text = _text(view)
    assert "push:moved push:no_move success" in text
    assert "push 3" in text                      # the state line: the push in flight, not a blank attempt
    assert "pushes" in text and "2 (moved 1, no_move 1)" in text
    # a push's outcomes are counted by the trial they were of: the next trial's summary starts afresh
    view.take(_push(6, 3, "collision", trial=2))
    view.take({"schema": "graspcell.summary/1", "cell": "cell0", "seq": 7, "trial": 2, "attempts": 0,
               "successes": 0, "success_rate": None, "mpph": None, "objects_left": 4, "done": False,
               "reason": None, "pushes": 1})
    assert "1 (collision 1)" in _text(view)


def test_a_summary_without_pushes_leaves_the_column_blank():
    view = CellView("cell0", alive=True)
    view.take({"schema": "graspcell.summary/1", "cell": "cell0", "seq": 1, "trial": 1, "attempts": 3,
               "successes": 2, "success_rate": 2 / 3, "mpph": 250.0, "objects_left": 1, "done": False,
               "reason": None})
    view.take({"schema": "graspcell.state/1", "cell": "cell0", "seq": 2, "trial": 1, "state": "approach",
               "attempt": 4, "gripper": "omni4", "policy": "fcn"})
    text = _text(view)
    assert "push" not in text.replace("pushes", "")
    assert " 4 " in text
