"""`graspcell collect`: self-supervised data collection into a dataset (controller/dataset.py).

    graspcell collect --preset 2Finger-RigidSoft-5K --attempts 500 --out data/rs-500
    graspcell collect --preset 2Finger-RigidSoft-5K --out data/rs-5k --workers 2 --resume

The same pick cycle as `graspcell run` (controller.runner.Runner on a controller.cell.Cell), with the
dataset recorder as one more listener: grasp, label by the cell's own verify step, put the object back
(`[task] place = "back"`), repeat until the dataset holds `[collect] attempts`. With `--workers K` the
cells run in K processes and publish their attempts over Zenoh to this process, which alone writes the
dataset (controller/jobs/collect_fleet.py).

SIGINT or SIGTERM: the attempt in flight finishes, the dataset is flushed, exit 0. SIGKILL: at most the
attempt in flight is lost; `--resume` continues to the requested count.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
import structlog

from controller.cell import Cell
from controller.config import CONFIG_DIR, Config
from adapters.core.errors import BadInput, RunFailure
from controller.jobs.run import _stop_on_signals
from controller.listeners.base import CycleListener
from controller.listeners.recorder import DatasetRecorder
from controller.results import code_version
from controller.runner import Runner

log = structlog.get_logger("graspcell.collect")

PRESET_DIR = CONFIG_DIR / "collect"


def preset_path(name: str) -> Path:
    """config/collect/<name>.toml; BadInput listing the presets when there is none of that name."""
    path = PRESET_DIR / f"{name}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in PRESET_DIR.glob("*.toml"))
        raise BadInput(f"--preset {name}: no such preset; known: {', '.join(known)}")
    return path


def derive_seed(base: int, session: int, rank: int, restart: int) -> int:
    """A cell's seed from the base seed, the writing session, the worker's rank and its restarts:
    resumed sessions and restarted workers never replay the scenes of earlier ones."""
    return int(np.random.SeedSequence([base, session, rank, restart]).generate_state(1)[0])


def cell_config(cfg: Config, *, seed: int, cell_id: str | None = None) -> Config:
    """`cfg` with the cell's seed (and the policy's own seed, when it has one) set from `seed`."""
    cell = cfg.cell.model_copy(update={"seed": seed, **({"id": cell_id} if cell_id else {})})
    policy = cfg.policy
    if getattr(policy, "seed", None) is not None:
        policy = policy.model_copy(update={"seed": derive_seed(policy.seed, seed, 0, 0)})
    return cfg.replace(cell=cell, policy=policy)


def open_writer(cfg: Config, out: str | Path, *, resume: bool, name: str | None):
    from controller.dataset import DatasetWriter  # pyarrow: only the process that writes needs it

    gripper = getattr(cfg.gripper, "config_id", cfg.gripper.type)
    return DatasetWriter(out, name=cfg.collect.name or name or Path(out).name, gripper=gripper,
                         objects=cfg.task.objects, config=cfg.to_dict(), code_version=code_version(),
                         resume=resume, shard_rows=cfg.collect.shard_rows, shard_age_s=cfg.collect.shard_age_s).open()


def collect_job(cfg: Config, out: str | Path, *, resume: bool = False, name: str | None = None,
                install_signals: bool = True, show_progress: bool = True) -> dict[str, Any]:
    """Collect until the dataset at `out` holds `cfg.collect.attempts`; returns its counts."""
    if cfg.task.place != "back":
        log.warning("collecting with [task] place = 'bin': the bin empties; presets use 'back'")
    if cfg.collect.workers > 0:
        from controller.jobs.collect_fleet import collect_fleet

        return collect_fleet(cfg, out, resume=resume, name=name, install_signals=install_signals,
                             show_progress=show_progress)
    target = cfg.collect.attempts
    writer = open_writer(cfg, out, resume=resume, name=name)
    try:
        session = writer.start_session(workers=0, target=target, overrides=list(cfg.overrides))
        log.info("collect", out=str(out), name=writer.info["name"], have=writer.attempts, target=target,
                 session=session, resolved=cfg.to_dict())
        if writer.attempts >= target:
            return _counts(writer)
        seed = derive_seed(cfg.cell.seed, session, 0, 0)
        writer.add_seed(session=session, worker=0, restart=0, seed=seed)
        run_cfg = cell_config(cfg, seed=seed)
        with CollectProgress(target, writer.attempts, writer.successes, show_progress) as progress:
            def sink(row: dict[str, Any], observation) -> bool:
                writer.note_frame(observation.width, observation.height, row["crop_px"])
                writer.append(row)
                progress.advance(row["label"])
                return writer.attempts < target

            recorder = DatasetRecorder(sink, cfg.collect.crop_px)
            run_cell(run_cfg, [recorder, IdleGuard(cfg.collect.idle_trials)], install_signals)
    finally:
        writer.close()
    return _counts(writer)


def run_cell(cfg: Config, listeners: list[CycleListener], install_signals: bool = True,
             on_runner: Callable[[Runner], None] | None = None) -> dict[str, Any]:
    """Trials, one after another (a new scene each), until a listener or a signal asks to stop."""
    with Cell(cfg) as cell:
        runner = Runner(cfg, cell, listeners, keep_records=False)
        if on_runner is not None:
            on_runner(runner)
        restore = _stop_on_signals(runner) if install_signals else None
        try:
            return runner.run(forever=True)
        finally:
            if restore:
                restore()


class IdleGuard(CycleListener):
    """Ends a collection whose scenes keep ending without an attempt (no grasp found, faults)."""

    def __init__(self, limit: int):
        self.limit = limit
        self.idle = 0

    def on_summary(self, runner, summary) -> None:
        if not summary["done"]:
            return
        self.idle = self.idle + 1 if summary["attempts"] == 0 else 0
        if self.idle >= self.limit and not runner.stopping:
            raise RunFailure(f"collection makes no progress: {self.idle} scenes in a row ended without an attempt "
                             f"(last reason: {summary['reason']}); check the world and policy")


def _counts(writer) -> dict[str, Any]:
    return {"out": str(writer.root), "name": writer.info["name"], "attempts": writer.attempts,
            "successes": writer.successes, "shards": writer.counts.shards}


# ---------------------------------------------------------------- progress


class CollectProgress:
    """A rich progress bar on stderr: attempts, successes, attempts/s, ETA (silent when off)."""

    def __init__(self, target: int, have: int, successes: int, enabled: bool = True):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.enabled = enabled
        self.successes = successes
        self._progress = Progress(
            TextColumn("collect"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[ok]} ok"),
            rate_column(), TextColumn("ETA"), TimeRemainingColumn(),
            console=Console(stderr=True), disable=not enabled,
        )
        self._task = self._progress.add_task("collect", total=target, completed=have, ok=successes, start=have)

    def advance(self, success: bool, n: int = 1) -> None:
        self.successes += int(success)
        self._progress.update(self._task, advance=n, ok=self.successes)

    def __enter__(self) -> "CollectProgress":
        self._progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._progress.stop()


def rate_column():
    """A rich column: attempts per second of this session (not counting a task's `start` field, what
    a resumed dataset already held)."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        def render(self, task) -> Text:
            elapsed = task.elapsed or 0.0
            done = task.completed - task.fields.get("start", 0)
            return Text(f"{done / elapsed:.1f} att/s" if elapsed > 0 else "- att/s")

    return RateColumn()


