"""`graspcell run`: the clutter-removal daemon, one process per cell.

    graspcell run --set world.type=scripted --set gripper.type=scripted --set policy.type=scripted \
        --trials 1 --out runs/dry
    graspcell run --forever          # a new scene after each trial, until `stop` or SIGINT/SIGTERM

With `[bus] enabled` the cell publishes its status and answers commands on Zenoh (controller/bus/session.py).
SIGINT/SIGTERM ask for a stop: the attempt in flight finishes, the trial ends at the next safe point,
its final summary is published, everything is undeclared and the session closed before the process
exits 0. A second signal stops at once (exit 130): the cycle is left where it is, and the results of
what finished are still written first; further signals until then are only counted.

With `--out DIR` each finished attempt is appended to DIR/attempts.jsonl as it happens (flushed:
controller/listeners/journal.py), so a killed run keeps them, and each trial's final summary to
DIR/trials.jsonl; a later run into DIR keeps a killed run's files (renamed attempts.cut-K.jsonl,
trials.cut-K.jsonl). The scoreboard keeps only running tallies, and results.json's `attempts` and
`trials` are read back from those files at the end, one at a time.

A run any of whose trials was ended by faults (`consecutive_faults_limit` in a row: end reason
`faults`) writes its results as any other, then fails: RunFailure, exit 1, one line naming the last
fault (which adapter call raised or overran, in which state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import structlog

from adapters.core.errors import RunFailure
from controller.config.compose import Config
from controller.cycle.commands import CommandQueue
from controller.cycle.listener import CycleListener
from controller.cycle.runner import Runner
from controller.cycle.scoreboard import Scoreboard
from controller.cycle.signals import SignalGuard
from controller.jobs.session import CellSession
from controller.listeners.results import prepare_out_dir, results_document, summary_table, write_results

log = structlog.get_logger("graspcell.run")


def run_job(cfg: Config, *, trials: int | None = None, forever: bool = False, out: str | Path | None = None,
            listeners: list[CycleListener] | None = None, install_signals: bool = True,
            print_table=print, commands: CommandQueue | None = None,
            signals: SignalGuard | None = None, record: str | Path | None = None) -> dict[str, Any]:
    """Runs the cell; `commands` steers it from outside (a thread of the caller's, a test), like the bus does.
    `signals`: handlers the caller installed on `commands` (the CLI keeps them to the process's end, so
    that no signal after the run's own handlers kills it); else `install_signals` installs them for the run.
    `record`: an .mcap file the cell's bus streams are recorded into (controller/listeners/mcap_record.py)."""
    out_dir = prepare_out_dir(out) if out is not None else None
    log.info("config", cell=cfg.cell.id, source=cfg.source, overrides=list(cfg.overrides), resolved=cfg.to_dict())
    # only tallies in memory: records and trial summaries are the journal's (or, without --out, nobody's)
    board = Scoreboard(keep_records=False, keep_summaries=False)
    session = CellSession(cfg, listeners=listeners, out=out_dir, commands=commands, scoreboard=board, record=record,
                          signals=signals if signals is not None else install_signals)
    try:
        with session:
            totals = session.run(trials=trials, forever=forever)
            resolved = session.live_cfg.to_dict()
            runner = session.runner
        table = summary_table(totals, title=f"graspcell run — cell {cfg.cell.id}")
        print_table(table)
        if out_dir is not None:
            doc = results_document(resolved, totals, [], trials=[])
            path = write_results(out_dir, doc, table, attempts_from=session.journal.path,
                                 trials_from=session.journal.trials_path)
            log.info("results written", path=str(path))
    finally:
        if session.journal is not None:
            session.journal.release()   # the --out lock, held until results.json is written
    if session.interrupted:
        raise KeyboardInterrupt   # exit 130, as a second signal asks, with the results written
    if runner.trials_ended_on_faults:
        raise _ended_on_faults(runner, totals)
    return totals


def _ended_on_faults(runner: Runner, totals: dict[str, Any]) -> RunFailure:
    """The run failed if any of its trials was ended by faults in a row: one line naming the last fault
    (its results are written by then); `totals` rides along for callers that want them."""
    trial, reason = runner.last_fault_ending
    failure = ended_on_faults(runner.trials_ended_on_faults, totals["trials"], f"trial {trial}", reason,
                              runner.cfg.cycle.consecutive_faults_limit)
    failure.totals = totals
    return failure


def ended_on_faults(n: int, of: int, where: str, reason: str, limit: int) -> RunFailure:
    """One line for `n` of `of` trials ended by `limit` faults in a row, the last of them in `where`."""
    reason = " ".join(reason.split())
    if of == 1:
        return RunFailure(f"{where} ended on faults ({limit} in a row); the last: {reason}")
    return RunFailure(f"{n} of {of} trials ended on faults ({limit} in a row); the last, in {where}: {reason}")
