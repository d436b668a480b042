"""Where one collection worker's time goes, attempt by attempt: the cycle's states (each the adapter
calls of that state: rendering in observe and verify, physics in the motions), the dataset
recorder (crop and PNG) and the writer (journal, fsync, Parquet), on the preset's own cell.

    .venv/bin/python benchmarks/collect_profile.py --preset 4Finger-SoftRigid-5K --attempts 200
    .venv/bin/python benchmarks/collect_profile.py --set camera.render=full --out /tmp/full.json

The cell runs through the session `graspcell collect` uses (collect_lib.run_cell), one worker in
this process; a listener stamps every transition (the time a state took is from entering it to
leaving it, on the runner's clock, so it holds its bounded adapter calls), the recorder is timed
around its hook and the writer around its append. Prints the shares and attempts/min and writes
benchmarks/results/collect_profile.json. Shares hold on a loaded machine; minutes do not.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from controller.config.compose import load_config
from controller.cycle.commands import CommandQueue
from controller.cycle.listener import CycleListener
from controller.jobs.collect import preset_path
from controller.jobs.collect_lib import cell_config, derive_seed, open_writer, run_cell
from controller.listeners.recorder import DatasetRecorder
from support import RESULTS

OUT = RESULTS / "collect_profile.json"


class PhaseTimer(CycleListener):
    """Wall time per state: from the transition into it to the transition out of it."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._entered: tuple[str, float] | None = None

    def on_trial_start(self, view) -> None:
        self._entered = ("idle", time.perf_counter())

    def on_transition(self, view, event, source, target) -> None:
        now = time.perf_counter()
        if self._entered is not None:
            state, since = self._entered
            self.seconds[state] = self.seconds.get(state, 0.0) + now - since
        self._entered = (target, now)


def time_calls(cls, names: tuple[str, ...], seconds: dict[str, float]) -> None:
    """Wrap `cls`'s methods `names` so that each call's wall time adds to `seconds[name]` (the world's
    own calls, inside the states that make them)."""
    for name in names:
        original = getattr(cls, name)

        def timed(self, *a, _original=original, _name=name, **k):
            start = time.perf_counter()
            try:
                return _original(self, *a, **k)
            finally:
                seconds[_name] = seconds.get(_name, 0.0) + time.perf_counter() - start

        setattr(cls, name, timed)


class TimedRecorder(DatasetRecorder):
    """The dataset recorder, its hook timed (the crop and its PNG, and the sink's writer append)."""

    seconds = 0.0

    def on_attempt(self, view, attempt) -> None:
        start = time.perf_counter()
        super().on_attempt(view, attempt)
        self.seconds += time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="4Finger-SoftRigid-5K")
    ap.add_argument("--attempts", type=int, default=200)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="config overrides, e.g. --set camera.render=full")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    cfg = load_config(preset_path(args.preset), [f"collect.attempts={args.attempts}", "log.level=warning",
                                                 *args.overrides])
    timer = PhaseTimer()
    writer_s = [0.0]
    world_calls: dict[str, float] = {}
    from adapters.pybullet.world import PybulletWorld

    time_calls(PybulletWorld, ("capture", "verify_frame", "new_scene", "approach", "lift", "place", "home"), world_calls)
    with tempfile.TemporaryDirectory() as tmp:
        writer = open_writer(cfg, Path(tmp) / "ds", resume=False, name=args.preset)
        session = writer.start_session(workers=0, target=args.attempts, overrides=[])
        seed = derive_seed(cfg.cell.seed, session, 0, 0)
        writer.add_seed(session=session, worker=0, restart=0, seed=seed)

        def sink(row, observation) -> bool:   # what collect_job's sink does, the append timed
            start = time.perf_counter()
            writer.note_frame(observation.width, observation.height, row["crop_px"])
            writer.append(row)
            writer_s[0] += time.perf_counter() - start
            return writer.attempts < args.attempts

        commands = CommandQueue()
        recorder = TimedRecorder(sink, commands, cfg.collect.crop_px)
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            run_cell(cell_config(cfg, seed=seed), [timer, recorder], commands, install_signals=False)
        finally:
            writer.close()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        attempts = writer.attempts
    states = dict(sorted(timer.seconds.items(), key=lambda kv: -kv[1]))
    # the recorder's hook runs inside the transition that ends an attempt: take it out of that state
    parts = {f"state {k}": v for k, v in states.items()}
    parts["recorder (crop, PNG)"] = recorder.seconds - writer_s[0]
    parts["writer (journal, fsync, Parquet)"] = writer_s[0]
    parts.update({f"  world.{k} (in its state)": v for k, v in sorted(world_calls.items(), key=lambda kv: -kv[1])})
    total = sum(states.values())
    rows = [{"part": k, "seconds": round(v, 3), "share": round(v / wall, 4),
             "ms_per_attempt": round(1000 * v / max(1, attempts), 2)} for k, v in parts.items()]
    print(f"{args.preset} {' '.join(args.overrides)}: {attempts} attempts in {wall:.1f} s = {60 * attempts / wall:.0f} attempts/min "
          f"(CPU {cpu:.1f} s; load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    for r in rows:
        print(f"  {r['part']:34} {r['ms_per_attempt']:8.1f} ms/attempt  {100 * r['share']:5.1f}%")
    print(f"  (states together {100 * total / wall:.1f}% of the wall time; the recorder's hook and the world's "
          "calls are inside them)")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"schema": "graspcell.bench.collect_profile/1", "preset": args.preset,
                                    "overrides": args.overrides,
                                    "attempts": attempts, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                                    "attempts_per_min": round(60 * attempts / wall, 1), "rows": rows,
                                    "load": os.getloadavg()[0], "cpu": platform.processor() or platform.machine()},
                                   indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
