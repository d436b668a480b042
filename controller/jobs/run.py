"""`graspcell run`: the clutter-removal daemon, one process per cell.

    graspcell run --set world.type=scripted --set gripper.type=scripted --set policy.type=scripted \
        --trials 1 --out runs/dry
    graspcell run --forever          # a new scene after each trial, until `stop` or SIGINT/SIGTERM

With `[bus] enabled` the cell publishes its status and answers commands on Zenoh (controller/bus.py).
SIGINT/SIGTERM ask for a stop: the attempt in flight finishes, the trial ends at the next safe point,
its final summary is published, everything is undeclared and the session closed before the process
exits 0. A second signal stops at once (exit 130).

A run any of whose trials was ended by faults (`consecutive_faults_limit` in a row: end reason
`faults`) writes its results as any other, then fails: RunFailure, exit 1, one line naming the last
fault (which adapter call raised or overran, in which state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import structlog

from adapters.core.errors import RunFailure
from controller.cell import Cell
from controller.commands import CommandQueue
from controller.config import Config
from controller.listeners.base import CycleListener
from controller.listeners.log import LogListener
from controller.results import prepare_out_dir, results_document, summary_table, write_results
from controller.runner import Runner
from controller.signals import stop_on_signals

log = structlog.get_logger("graspcell.run")


def run_job(cfg: Config, *, trials: int | None = None, forever: bool = False, out: str | Path | None = None,
            listeners: list[CycleListener] | None = None, install_signals: bool = True,
            print_table=print, commands: CommandQueue | None = None) -> dict[str, Any]:
    """Runs the cell; `commands` steers it from outside (a thread of the caller's, a test), like the bus does."""
    out_dir = prepare_out_dir(out) if out is not None else None
    trials = trials or cfg.task.trials
    log.info("config", cell=cfg.cell.id, source=cfg.source, overrides=list(cfg.overrides), resolved=cfg.to_dict())
    all_listeners: list[CycleListener] = [LogListener(), *(listeners or [])]
    commands = commands or CommandQueue()
    bus = _open_bus(cfg)
    try:
        if bus is not None:
            from controller.listeners.bus import BusPublisher

            all_listeners.append(BusPublisher(bus, cfg, commands))
        with Cell(cfg) as cell:
            runner = Runner(cell, all_listeners, commands=commands)
            restore = stop_on_signals(lambda: commands.put("stop")) if install_signals else None
            try:
                totals = runner.run(trials=trials, forever=forever)
            finally:
                if restore:
                    restore()
            resolved = runner.cfg.to_dict()
    finally:
        if bus is not None:
            bus.close()  # undeclares the token, queryables and publishers: no hang at exit
    table = summary_table(totals, title=f"graspcell run — cell {cfg.cell.id}")
    print_table(table)
    if out_dir is not None:
        board = runner.scoreboard
        doc = results_document(resolved, totals, board.records, trials=board.summaries)
        path = write_results(out_dir, doc, table)
        log.info("results written", path=str(path))
    if runner.trials_ended_on_faults:
        raise _ended_on_faults(runner, totals)
    return totals


def _ended_on_faults(runner: Runner, totals: dict[str, Any]) -> RunFailure:
    """The run failed if any of its trials was ended by faults in a row: one line naming the last fault
    (its results are written by then); `totals` rides along for callers that want them."""
    trial, reason = runner.last_fault_ending
    reason = " ".join(reason.split())
    n, of = runner.trials_ended_on_faults, totals["trials"]
    limit = runner.cfg.cycle.consecutive_faults_limit
    if of == 1:
        text = f"trial {trial} ended on faults ({limit} in a row); the last: {reason}"
    else:
        text = f"{n} of {of} trials ended on faults ({limit} in a row); the last, in trial {trial}: {reason}"
    failure = RunFailure(text)
    failure.totals = totals
    return failure


def _open_bus(cfg: Config):
    if not cfg.bus.enabled:
        return None
    from controller.bus import BusSession

    bus = BusSession.open(cfg.bus, name=cfg.cell.id)
    log.info("bus open", cell=cfg.cell.id, mode=bus.plan.mode, listen=bus.plan.listen, connect=bus.plan.connect)
    return bus
