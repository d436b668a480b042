"""The run's bookkeeping, as a listener: attempt records, the tallies of the trial and of the run,
the trials' final summaries, and the objects placed and removed.

    board = Scoreboard()
    runner = Runner(cell, listeners=[...], scoreboard=board)   # the runner feeds it first
    runner.run(trials=3)
    board.totals(), board.records, board.summaries, board.trials
    Scoreboard(keep_records=False, keep_summaries=False)       # the daemon: running tallies only

Objects are counted from the views: a trial's `start` transition reports the objects its new scene
placed (`objects_left`), and each `placed` transition removes what `objects_left` went down by.
"""

from __future__ import annotations

from typing import Any

from controller.cycle.listener import CycleListener, CycleView
from controller.cycle.metrics import Tally, bin_clear_figures, wilson
from controller.cycle.records import Attempt, PushAttempt, trial_summary


class Scoreboard(CycleListener):
    def __init__(self, keep_records: bool = True, keep_summaries: bool = True):
        self.keep_records = keep_records   # off for long collections: the listeners keep what they need
        self.keep_summaries = keep_summaries   # off for the daemon: its journal keeps them (listeners/journal.py)
        self.trials_done = 0
        self.trials_bin_clear = 0                          # trials that ended with the bin empty
        self.records: list[dict[str, Any]] = []
        self.summaries: list[dict[str, Any]] = []          # each trial's final summary
        self.trial_objects: list[tuple[int, int]] = []     # (placed, removed) of each trial, beside summaries
        self.trial_tally = Tally()
        self.run_tally = Tally()
        self.objects_placed = 0
        self.objects_removed = 0
        self._trial_start = (0, 0)
        self._left: int | None = None

    @property
    def attempts(self) -> int:
        """Attempts finished in the run so far (kept or not)."""
        return self.run_tally.n

    @property
    def pushes(self) -> int:
        """Pushes finished in the run so far."""
        return self.run_tally.pushes

    # ------------------------------------------------------------ fed by the runner
    def on_trial_start(self, view: CycleView) -> None:
        self.trial_tally = Tally()
        self._trial_start = (self.objects_placed, self.objects_removed)
        self._left = view.objects_left

    def on_transition(self, view: CycleView, event: str, source: str, target: str) -> None:
        left = view.objects_left
        if event == "start":
            self.objects_placed += left or 0
        elif event == "placed" and self._left is not None:
            self.objects_removed += max(0, self._left - left)
        self._left = left

    def on_attempt(self, view: CycleView, attempt: Attempt) -> None:
        if self.keep_records:
            self.records.append(attempt.json)   # the record only: no frames kept
        self.trial_tally.add(attempt)
        self.run_tally.add(attempt)

    def on_push(self, view: CycleView, push: PushAttempt) -> None:
        if self.keep_records:
            self.records.append(push.json)
        self.trial_tally.add(push)
        self.run_tally.add(push)

    def on_summary(self, view: CycleView, summary: dict[str, Any]) -> None:
        if summary["done"]:
            self.trials_done += 1
            self.trials_bin_clear += summary.get("reason") == "bin_clear"
            if not self.keep_summaries:
                return
            self.summaries.append(summary)
            self.trial_objects.append((self.objects_placed - self._trial_start[0],
                                       self.objects_removed - self._trial_start[1]))

    # ------------------------------------------------------------ read
    def summary(self, view: CycleView, *, done: bool, reason: str | None) -> dict[str, Any]:
        """The trial's summary now (`graspcell.summary/1` fields); the final one also names its scene seed."""
        out = trial_summary(view.trial, self.trial_tally, objects_left=view.objects_left, done=done, reason=reason)
        if done:
            out["scene_seed"] = view.scene_seed
        return out

    def totals(self) -> dict[str, Any]:
        out = self.run_tally.totals(placed=self.objects_placed, removed=self.objects_removed)
        out["trials"] = self.trials_done
        out.update(bin_clear_figures(self.trials_bin_clear, self.trials_done))
        return out

    @property
    def trials(self) -> list[dict[str, Any]]:
        """Each finished trial's summary with its objects placed and removed and its declutter rate."""
        return [{**s, "objects_placed": p, "objects_removed": r, "declutter_rate": r / p if p else 0.0,
                 "declutter_rate_ci95": list(wilson(r, p))}
                for s, (p, r) in zip(self.summaries, self.trial_objects)]
