"""Appends each finished attempt to `DIR/attempts.jsonl` as it happens: one JSON object a line,
flushed before the cycle goes on, so a run killed at any moment (even `kill -9`) keeps every attempt
it finished; each finished trial's final summary likewise to `DIR/trials.jsonl`. `graspcell run --out DIR` builds `results.json`'s `attempts` from this file at the end
(controller/results.py `iter_journal`), so the daemon holds only running tallies in memory.

    journal = AttemptJournal(out_dir)          # opens DIR/attempts.jsonl and DIR/trials.jsonl
    runner = Runner(cell, [journal], scoreboard=Scoreboard(keep_records=False, keep_summaries=False))
    ...
    journal.close()

The files are the run's: existing ones in DIR are replaced when the run starts.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from controller.listeners.base import CycleListener, CycleView
from controller.results import jsonable

JOURNAL_NAME = "attempts.jsonl"
TRIALS_NAME = "trials.jsonl"


class AttemptJournal(CycleListener):
    def __init__(self, out_dir: str | Path):
        self.path = Path(out_dir) / JOURNAL_NAME
        self.trials_path = Path(out_dir) / TRIALS_NAME
        self._file = open(self.path, "w", encoding="utf-8")   # noqa: SIM115 - closed by close()
        self._trials = open(self.trials_path, "w", encoding="utf-8")   # noqa: SIM115
        self.lines = 0

    def on_attempt(self, view: CycleView, record: dict[str, Any]) -> None:
        _append(self._file, record)
        self.lines += 1

    def on_summary(self, view: CycleView, summary: dict[str, Any]) -> None:
        if summary["done"]:
            _append(self._trials, summary)

    def close(self) -> None:
        for f in (self._file, self._trials):
            if not f.closed:
                f.close()


def _append(f, record: dict[str, Any]) -> None:
    line = json.dumps(record, default=jsonable, separators=(",", ":")) + "\n"
    f.write(line)   # one write of the whole line, then flushed: a kill leaves whole lines
    f.flush()
