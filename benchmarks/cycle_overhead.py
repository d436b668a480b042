"""The pick cycle's control overhead: cycles per second with scripted adapters that return at once.

    .venv/bin/python benchmarks/cycle_overhead.py [--cycles 2000] [--repeats 3]

Three figures, measured in the same process so that their ratios hold on a noisy machine:
- machine: the declared state machine alone, one cycle of events per loop (python-statemachine's cost);
- adapters: the scripted adapter calls of one cycle made directly, no machine, no worker thread;
- runner: the full cycle — runner, bounded calls on the worker thread, failure memory, verify step,
  the snapshot of each transition, records and summaries (the scoreboard), one listener — i.e. what
  `graspcell run` does per attempt;
- runner_pinned: the same with `[cycle] pin_cpu` (runner and worker threads on one CPU).
Writes benchmarks/results/cycle_overhead.json.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from support import ROOT, write_json  # noqa: E402

from adapters.core.values import ToolTarget  # noqa: E402
from controller.cycle.cell import Cell  # noqa: E402
from controller.config.compose import build_config  # noqa: E402
from controller.cycle.listener import CycleListener  # noqa: E402
from controller.cycle.machine import PickCycle  # noqa: E402
from controller.jobs.session import CellSession  # noqa: E402
from controller.cycle.verify import Verifier  # noqa: E402

SUCCESS_CYCLE = ["observed", "planned", "reached", "closed", "lifted", "verified_ok", "placed"]


def config(cycles: int, pin_cpu: int | None = None):
    return build_config({
        "cycle": {"pin_cpu": pin_cpu},
        "world": {"type": "scripted", "script": ["success"]},
        "gripper": {"type": "scripted"},
        "policy": {"type": "scripted", "fixed": True},
        "task": {"num_objects": 10, "attempts": cycles, "place": "back"},
        "bus": {"enabled": False},
    }, "<benchmark>")


def bench_machine(cycles: int) -> float:
    m = PickCycle(budget=cycles + 1)
    m.send("start")
    start = time.perf_counter()
    for _ in range(cycles):
        for event in SUCCESS_CYCLE:
            m.send(event, objects_left=5) if event == "observed" else m.send(event)
    return cycles / (time.perf_counter() - start)


def bench_adapters(cycles: int) -> float:
    cfg = config(cycles)
    with Cell(cfg) as cell:
        world, gripper, policy = cell.world, cell.gripper, cell.policy
        verifier = Verifier(cfg.verify)
        world.new_scene(0)
        target = ToolTarget(0.0, 0.0, 0.0, 0.0)
        start = time.perf_counter()
        for _ in range(cycles):
            obs = world.capture()
            before = world.verify_frame()
            world.objects_left()
            policy.plan(obs)
            world.approach(target)
            gripper.grip(30.0)
            world.lift()
            after = world.verify_frame()
            verifier.decide(gripper.profile, gripper.width(), before, after)
            world.truth()
            world.place("back")
            world.objects_left()
        return cycles / (time.perf_counter() - start)


class Count(CycleListener):
    def __init__(self):
        self.n = 0

    def on_attempt(self, view, attempt):
        self.n += 1


def bench_runner(cycles: int, pin_cpu: int | None = None) -> float:
    cfg = config(cycles, pin_cpu)
    counter = Count()
    # the session `graspcell run` drives a cell with (off the bus, no handlers); opening is not timed
    with CellSession(cfg, listeners=[counter], signals=False, bus=False, log_attempts=False) as session:
        start = time.perf_counter()
        session.run(trials=1)
        elapsed = time.perf_counter() - start
    assert counter.n == cycles, counter.n
    return cycles / elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "cycle_overhead.json"))
    args = ap.parse_args()
    import structlog

    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(40))  # warnings off the clock
    figures = {}
    import os

    pin = min(os.sched_getaffinity(0))
    benches = (("machine", bench_machine), ("adapters", bench_adapters), ("runner", bench_runner),
               ("runner_pinned", lambda n: bench_runner(n, pin_cpu=pin)))
    for name, fn in benches:
        runs = [fn(args.cycles) for _ in range(args.repeats)]
        figures[name] = {"cycles_per_s_median": statistics.median(runs), "cycles_per_s_max": max(runs), "runs": runs}
        print(f"{name:9s} {statistics.median(runs):9.0f} cycles/s (best {max(runs):.0f}, {args.repeats} runs of {args.cycles})")
    r = figures["runner"]["cycles_per_s_median"]
    per_cycle_ms = 1000 / r
    machine_share = (1000 / figures["machine"]["cycles_per_s_median"]) / per_cycle_ms
    adapter_share = (1000 / figures["adapters"]["cycles_per_s_median"]) / per_cycle_ms
    pinned = figures["runner_pinned"]["cycles_per_s_median"]
    print(f"runner: {per_cycle_ms:.3f} ms per cycle; machine {100 * machine_share:.0f}% of it, "
          f"scripted adapter work {100 * adapter_share:.0f}%; target >= 500 cycles/s: {'met' if r >= 500 else 'NOT met'}"
          f" (default), {'met' if pinned >= 500 else 'NOT met'} with [cycle] pin_cpu = {pin}")
    doc = {"benchmark": "cycle_overhead", "cycles": args.cycles, "repeats": args.repeats, "figures": figures,
           "runner_ms_per_cycle": per_cycle_ms, "machine_share": machine_share, "adapter_share": adapter_share,
           "target_cycles_per_s": 500, "python": platform.python_version(), "machine": platform.machine()}
    write_json(args.out, doc)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
