"""The dashboard's board keeps the pictures of the last attempts for the timeline of a page that opens
later: each attempt's frame, depth and verify views once, the latest last, old ones dropped."""

from __future__ import annotations

from controller.bus import messages as msgs
from controller.dashboard.board import KEPT_FRAMES, Board


def picture(schema: str, seq: int, attempt: int | None) -> dict:
    return {"schema": schema, "cell": "c", "seq": seq, "t": 1.0, "trial": 1, "attempt": attempt, "src": f"data:{seq}"}


def test_a_new_page_gets_each_attempts_pictures_once_oldest_first():
    board = Board()
    n = KEPT_FRAMES + 5
    for k in range(1, n + 1):
        for schema in (msgs.FRAME, msgs.DEPTH, msgs.VERIFY):
            board.take(picture(schema, k, k))
    board.take(picture(msgs.FRAME, n + 1, None))   # the empty bin: no attempt, not on the timeline
    q = board.subscribe()
    replay = [q.get_nowait() for _ in range(q.qsize())]
    for schema in (msgs.FRAME, msgs.DEPTH, msgs.VERIFY):
        attempts = [e["attempt"] for e in replay if e["schema"] == schema]
        kept = list(range(n - KEPT_FRAMES + 1, n + 1))
        if schema == msgs.FRAME:
            assert attempts == kept + [None]   # the timeline's, then the latest frame
        else:
            assert attempts == kept            # the latest is the last kept: not sent twice


def test_a_push_frame_is_kept_for_the_timeline_by_its_push_number():
    board = Board()
    board.take({**picture(msgs.FRAME, 1, None), "event": "push_planned", "push_number": 1,
                "push": {"u_px": 10.0, "v_px": 20.0, "angle_rad": 0.0, "length_m": 0.1, "length_px": 80.0,
                         "reason": "clutter"}})
    board.take(picture(msgs.FRAME, 2, 1))              # the grasp after it: attempt 1
    board.take(picture(msgs.FRAME, 3, None))           # the empty bin: neither
    q = board.subscribe()
    frames = [e for e in (q.get_nowait() for _ in range(q.qsize())) if e["schema"] == msgs.FRAME]
    assert [(e.get("push_number"), e["attempt"]) for e in frames] == [(1, None), (None, 1), (None, None)]


def summary(seq: int, trial: int, done: bool, reason: str | None, pushes: int = 0) -> dict:
    return {"schema": msgs.SUMMARY, "cell": "c", "seq": seq, "t": 1.0, "trial": trial, "attempts": 1,
            "done": done, "reason": reason, "pushes": pushes}


def attempt(seq: int, number: int, kind: str | None, outcome: str) -> dict:
    out = {"schema": msgs.ATTEMPT, "cell": "c", "seq": seq, "t": 1.0, "trial": 1, "attempt": number,
           "outcome": outcome, "success": outcome == "success"}
    return out if kind is None else {**out, "kind": kind}


def test_pushes_are_counted_apart_and_a_new_page_learns_how_the_trials_ended():
    board = Board()
    for k, (kind, outcome) in enumerate([(None, "empty"), ("push", "moved"), ("grasp", "success"),
                                         ("push", "no_move"), ("push", "moved")], start=1):
        board.take(attempt(k, k, kind, outcome))
    board.take(summary(1, 1, False, None))
    board.take(summary(2, 1, True, "bin_clear", pushes=3))
    board.take(summary(3, 2, True, "no_grasp"))
    board.take(summary(4, 3, False, None))
    cell = board.snapshot()["c"]
    assert (cell["attempts"], cell["pushes"], cell["push_outcomes"]) == (2, 3, {"moved": 2, "no_move": 1})
    assert (cell["trials_ended"], cell["trials_bin_clear"]) == (2, 1)
    q = board.subscribe()
    summaries = [e for e in (q.get_nowait() for _ in range(q.qsize())) if e["schema"] == msgs.SUMMARY]
    assert [(e["trial"], e["reason"]) for e in summaries] == [(1, "bin_clear"), (2, "no_grasp"), (3, None)]
    board.take(summary(5, 3, True, "bin_clear"))   # the latest is an ended trial's: sent once, last
    q = board.subscribe()
    summaries = [e for e in (q.get_nowait() for _ in range(q.qsize())) if e["schema"] == msgs.SUMMARY]
    assert [e["seq"] for e in summaries] == [2, 3, 5]
