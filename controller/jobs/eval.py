"""`graspcell eval`: the paper's benchmarks, each run through the ordinary cycle (controller/jobs/session.py).

    graspcell eval single --set policy.type=heuristic --set gripper.type=omni4 \
        --objects ycb_l1+ycb_l2 --attempts-per-object 10 --seeds 0 --out runs/heuristic-omni4
    graspcell eval clutter --objects ycb_l1+ycb_l2 --trials 5 --attempts 20 --seeds 0 100 --out runs/clutter

`single`: each object of the sets alone in the bin (`[task] objects = "<set>:<name>"`,
`num_objects = 1`, the names from `World.set_members`), `attempts` attempts each, each attempt on
its own scene (the object dropped alone from scene seed `seed + k - 1` for attempt k: one trial
per attempt); per-object, per-level and per-seed success rates. `clutter`: `trials` clutter-removal trials of `attempts` attempts on
`num_objects` objects; the trial ends when the bin is clear or the budget is spent (the paper's
protocol) unless the config gives `cycle.consecutive_failures_limit` (its file or a `--set`); success and declutter rates.

Each seed is one repetition of the whole benchmark with `[cell] seed` set to it (clutter trial k
uses the scene seed `seed + k - 1`). `results.json` is rewritten after every run, so an interrupted
evaluation keeps what it finished. An evaluation in which faults in a row ended any trial fails once
its results are written (RunFailure, one line naming the last fault), as `graspcell run` does.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Callable

import structlog

from controller.cycle.cell import build_world
from controller.config.compose import Config
from adapters.base import NamedObjects
from adapters.core.errors import BadInput, ConfigError
from controller.jobs.eval_report import (clutter_table, group_runs, level_of, plot_rates, scheduled_block,
                                         single_table)
from controller.cycle.listener import CycleListener
from controller.cycle.scoreboard import Scoreboard
from controller.cycle.metrics import bin_clear_figures, totals, wilson
from controller.listeners.results import prepare_out_dir, results_document, write_results
from controller.jobs.session import CellSession

log = structlog.get_logger("graspcell.eval")


def eval_single(cfg: Config, *, out: str | Path, seeds: list[int] | None = None,
                listeners: list[CycleListener] | None = None, print_table: Callable[[str], Any] = print) -> dict[str, Any]:
    """Returns the results document (also written to `out`)."""
    out_dir = prepare_out_dir(out)
    seeds = check_seeds(seeds, cfg)
    n = cfg.task.attempts
    # One protocol for every single-object figure: each attempt is its own scene, the object dropped
    # alone from scene seed S + k - 1 for attempt k (as benchmarks/calibrate.py does). A miss then
    # leaves nothing behind: not the object where the last grasp pushed it, nor the failure memory
    # that would forbid a deterministic policy its one grasp and end the trial with attempts owed.
    base = cfg.derive({"task": {"num_objects": 1, "trials": n, "attempts": 1, "place": "back"},
                        "cycle": {"consecutive_failures_limit": 1}, "policy": {"push": False}})   # Table I: grasps
    names = single_objects(base)
    log.info("eval single", objects=cfg.task.objects, count=len(names), attempts_per_object=n, seeds=seeds,
             resolved=base.to_dict())
    protocol = {"kind": "single", "objects": cfg.task.objects, "object_names": names,
                "attempts_per_object": n, "seeds": seeds, "between_attempts": "scene re-dropped"}
    runs: list[dict[str, Any]] = []
    records: list[dict[str, Any]] = []
    doc: dict[str, Any] = {}
    faults = FaultTally()
    for seed in seeds:
        for name in names:
            run_cfg = base.derive({"task": {"objects": name}, "cell": {"seed": seed}})
            board = run_cell(run_cfg, listeners, faults, f"{name} at seed {seed}")
            tagged = [{**r, "object": name, "level": level_of(name), "seed": seed} for r in board.records]
            reasons = Counter(s.get("reason") for s in board.summaries)
            runs.append({"object": name, "level": level_of(name), "seed": seed,
                         "scene_seeds": [s.get("scene_seed") for s in board.summaries],
                         "attempted": len(tagged), "not_attempted": max(0, n - len(tagged)),
                         "reasons": dict(sorted(reasons.items()))})
            records += tagged
            doc = _single_document(base, protocol, runs, records)
            write_results(out_dir, doc, single_table(doc))
    table = single_table(doc)  # as written after the last run
    plot_rates(out_dir / "per_object.png",
               [(name, b["level"], b["success_rate"], b["success_rate_ci95"]) for name, b in doc["per_object"].items()],
               title=f"eval single: {cfg.policy.type} policy, {cfg.gripper.type} gripper")
    print_table(table)
    faults.check(len(seeds) * len(names) * n)
    return doc


def _single_document(base: Config, protocol: dict[str, Any], runs: list[dict[str, Any]],
                     records: list[dict[str, Any]]) -> dict[str, Any]:
    missing = sum(r["not_attempted"] for r in runs)
    return results_document(
        base.to_dict(), scheduled_block(records, missing), records, protocol=protocol,
        per_level=group_runs(runs, records, "level"), per_object=group_runs(runs, records, "object"),
        per_seed=group_runs(runs, records, "seed"), runs=runs,
    )


def eval_clutter(cfg: Config, *, out: str | Path, seeds: list[int] | None = None,
                 listeners: list[CycleListener] | None = None, print_table: Callable[[str], Any] = print) -> dict[str, Any]:
    """Returns the results document (also written to `out`)."""
    out_dir = prepare_out_dir(out)
    seeds = check_seeds(seeds, cfg)
    changes: dict[str, Any] = {"task": {"place": "bin"}}
    if not cfg.is_given("cycle.consecutive_failures_limit"):   # the paper's trial: no early end
        changes["cycle"] = {"consecutive_failures_limit": cfg.task.attempts}
    base = cfg.derive(changes)
    t = base.task
    log.info("eval clutter", objects=t.objects, num_objects=t.num_objects, trials=t.trials,
             attempts=t.attempts, seeds=seeds, resolved=base.to_dict())
    protocol = {"kind": "clutter", "objects": t.objects, "num_objects": t.num_objects, "trials": t.trials,
                "attempts": t.attempts, "seeds": seeds}
    trials: list[dict[str, Any]] = []
    records: list[dict[str, Any]] = []
    doc: dict[str, Any] = {}
    faults = FaultTally()
    for seed in seeds:
        board = run_cell(base.derive({"cell": {"seed": seed}}), listeners, faults, f"seed {seed}")
        records += [{**r, "seed": seed} for r in board.records]
        trials += [{**s, "seed": seed} for s in board.trials]
        doc = _clutter_document(base, protocol, trials, records)
        write_results(out_dir, doc, clutter_table(doc))
    table = clutter_table(doc)  # as written after the last run
    plot_rates(out_dir / "per_trial.png",
               [(f"s{tr['seed']} t{tr['trial']}", "success", tr["success_rate"], tr["success_rate_ci95"])
                for tr in trials]
               + [(f"s{tr['seed']} t{tr['trial']}", "declutter", tr["declutter_rate"], tr["declutter_rate_ci95"])
                  for tr in trials],
               title=f"eval clutter: {cfg.policy.type} policy, {cfg.gripper.type} gripper", ylabel="rate")
    print_table(table)
    faults.check(len(trials))
    return doc


def _clutter_document(base: Config, protocol: dict[str, Any], trials: list[dict[str, Any]],
                      records: list[dict[str, Any]]) -> dict[str, Any]:
    placed = sum(tr["objects_placed"] for tr in trials)
    removed = sum(tr["objects_removed"] for tr in trials)
    t = totals(records, placed=placed, removed=removed)
    t["declutter_rate_ci95"] = list(wilson(removed, placed))
    t["trials"] = len(trials)
    # as the run's totals count them (Scoreboard.totals): how many trials ended with the bin clear
    t.update(bin_clear_figures(sum(tr.get("reason") == "bin_clear" for tr in trials), len(trials)))
    per_seed = {}
    for seed in protocol["seeds"]:
        mine = [tr for tr in trials if tr["seed"] == seed]
        if mine:
            p, r = sum(tr["objects_placed"] for tr in mine), sum(tr["objects_removed"] for tr in mine)
            block = totals([rec for rec in records if rec["seed"] == seed], placed=p, removed=r)
            block["declutter_rate_ci95"] = list(wilson(r, p))
            per_seed[str(seed)] = block
    return results_document(base.to_dict(), t, records, protocol=protocol, trials=trials, per_seed=per_seed)


# ---------------------------------------------------------------- running and config


class FaultTally:
    """The trials of an evaluation's runs that faults in a row ended, and the last such fault: an
    evaluation with any is no measurement of the policy (a plan that raised in every trial once scored
    a model 0% as if it had missed), so it fails once its results are written (`check`)."""

    def __init__(self) -> None:
        self.trials = 0
        self.last: tuple[str, str] | None = None
        self.limit = 0

    def add(self, session: CellSession, where: str) -> None:
        runner = session.runner
        if runner is not None and runner.trials_ended_on_faults:
            self.trials += runner.trials_ended_on_faults
            trial, reason = runner.last_fault_ending
            self.last, self.limit = (f"{where}, trial {trial}", reason), runner.cfg.cycle.consecutive_faults_limit

    def check(self, of: int) -> None:
        if self.trials:
            from controller.jobs.run import ended_on_faults

            raise ended_on_faults(self.trials, of, *self.last, self.limit)


def run_cell(cfg: Config, listeners: list[CycleListener] | None = None, faults: FaultTally | None = None,
             where: str = "") -> Scoreboard:
    """One run of the ordinary cycle on a fresh cell, off the bus; its scoreboard (records, summaries,
    trials). Trials that faults ended are counted in `faults`, under `where`."""
    with CellSession(cfg, listeners=listeners, signals=False, bus=False) as session:
        session.run()
    if faults is not None:
        faults.add(session, where)
    return session.scoreboard


def single_objects(cfg: Config) -> list[str]:
    """The one-object specs of `cfg.task.objects`, as the configured world names them."""
    world = build_world(cfg)  # no I/O: nothing to close
    if not isinstance(world, NamedObjects):
        raise ConfigError(f"world.type: '{cfg.world.type}' cannot put one named object in the bin, "
                          f"which eval single needs (adapters.base.NamedObjects); the scripted world can")
    try:
        names = world.set_members(cfg.task.objects)
    except ValueError as exc:
        raise ConfigError(f"task.objects: {exc}") from None
    if not names:
        raise ConfigError(f"task.objects: '{cfg.task.objects}' names no object")
    return list(names)


def check_seeds(seeds: list[int] | None, cfg: Config) -> list[int]:
    if not seeds:
        return [cfg.cell.seed]
    for s in seeds:
        if not isinstance(s, int) or s < 0:
            raise BadInput(f"--seeds {s}: seeds are integers >= 0")
    if len(set(seeds)) != len(seeds):
        raise BadInput(f"--seeds {' '.join(map(str, seeds))}: a seed is repeated; each seed is one repetition")
    return list(seeds)
