"""What the collection jobs share: seeds, the cell's config, the dataset writer, one cell run.

Used by the single-process job (controller/jobs/collect.py), the fleet's recorder
(controller/jobs/collect_fleet.py) and its workers (controller/jobs/collect_worker.py); it imports none of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.cycle.commands import CommandQueue
from controller.config.compose import Config
from controller.cycle.listener import CycleListener
from controller.listeners.idle_guard import IdleGuard
from controller.listeners.results import code_version
from controller.cycle.scoreboard import Scoreboard
from controller.jobs.session import CellSession


def derive_seed(base: int, session: int, rank: int, restart: int) -> int:
    """A cell's seed from the base seed, the writing session, the worker's rank and its restarts:
    resumed sessions and restarted workers never replay the scenes of earlier ones."""
    return int(np.random.SeedSequence([base, session, rank, restart]).generate_state(1)[0])


def cell_config(cfg: Config, *, seed: int, cell_id: str | None = None) -> Config:
    """`cfg` with the cell's seed (and the policy's own seed, when it has one) set from `seed`, and no
    pushes: a collection records grasps (what a push does is no grasp label)."""
    cell = cfg.cell.model_copy(update={"seed": seed, **({"id": cell_id} if cell_id else {})})
    policy = cfg.policy.model_copy(update={"push": False})
    if getattr(policy, "seed", None) is not None:
        policy = policy.model_copy(update={"seed": derive_seed(policy.seed, seed, 0, 0)})
    return cfg.replace(cell=cell, policy=policy)


def open_writer(cfg: Config, out: str | Path, *, resume: bool, name: str | None):
    from policies.dataset.writer import DatasetWriter  # pyarrow: only the process that writes needs it

    gripper = getattr(cfg.gripper, "config_id", cfg.gripper.type)
    return DatasetWriter(out, name=cfg.collect.name or name or Path(out).name, gripper=gripper,
                         objects=cfg.task.objects, config=cfg.to_dict(), code_version=code_version(),
                         resume=resume, shard_rows=cfg.collect.shard_rows, shard_age_s=cfg.collect.shard_age_s).open()


def run_cell(cfg: Config, listeners: list[CycleListener], commands: CommandQueue,
             install_signals: bool = True) -> dict[str, Any]:
    """Trials, one after another (a new scene each), until a listener, a signal or whoever holds
    `commands` asks to stop; RunFailure when the scenes kept ending without an attempt
    (`[collect] idle_trials` in a row, controller/listeners/idle_guard.py)."""
    guard = IdleGuard(cfg.collect.idle_trials, commands)
    with CellSession(cfg, listeners=[*listeners, guard], commands=commands, signals=install_signals, bus=False,
                     scoreboard=Scoreboard(keep_records=False), log_attempts=False) as session:
        totals = session.run(forever=True)
    if guard.failure is not None:
        raise guard.failure
    if session.interrupted:
        raise KeyboardInterrupt   # a second signal: stopped at once, what was recorded is kept
    return totals


def dataset_counts(writer) -> dict[str, Any]:
    """What a collection reports: the dataset's path, name, attempts, successes and shards."""
    return {"out": str(writer.root), "name": writer.info["name"], "attempts": writer.attempts,
            "successes": writer.successes, "shards": writer.counts.shards}
