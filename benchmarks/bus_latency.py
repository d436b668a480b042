"""The bus's cost: transition-to-subscriber latency on loopback, and the bus's share of a scripted cycle.

    .venv/bin/python benchmarks/bus_latency.py [--attempts 300] [--paced-attempts 150] [--repeats 3]

Latency: a scripted cell runs in this process with the bus on; an independent subscriber (plain zenoh,
another process, peer on 127.0.0.1) stamps each state message on arrival. A listener placed before
the bus publisher stamps each transition as the runner reports it, so a figure is: transition
reported -> JSON built -> put -> loopback TCP -> the subscriber's callback. Two loads:
- burst: adapters return at once, ~10 transitions within ~2 ms per attempt (a worst case);
- paced: the scripted world waits its (shortened) motion times, transitions milliseconds apart as
  on a real cell (whose motions take seconds).
Overhead: the same non-waiting scripted run with the bus off and on (a subscriber connected), wall
time per attempt in the same process, plus the time spent inside the bus publisher's hooks; shares are
given of that compute-only cycle and of the scripted cycle's own duration (t_c + t_e as reported).
Writes benchmarks/results/bus_latency.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from support import ROOT, write_json  # noqa: E402

from support import free_port
from controller.config.compose import build_config  # noqa: E402
from controller.jobs.run import run_job  # noqa: E402
from controller.cycle.listener import CycleListener  # noqa: E402

SUBSCRIBER = r"""
import json, sys, threading, time, zenoh
listen, out_path, cell = sys.argv[1], sys.argv[2], sys.argv[3]
conf = zenoh.Config()
conf.insert_json5("mode", '"peer"')
conf.insert_json5("listen/endpoints", json.dumps([listen]))
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("scouting/gossip/enabled", "false")
arrivals = {}
done = threading.Event()
def on_state(sample):
    now = time.time()
    msg = json.loads(sample.payload.to_string())
    arrivals[msg["seq"]] = now
def on_summary(sample):
    if json.loads(sample.payload.to_string())["done"]:
        done.set()
with zenoh.open(conf) as s:
    a = s.declare_subscriber(f"graspcell/{cell}/status/state", on_state)
    b = s.declare_subscriber(f"graspcell/{cell}/status/summary", on_summary)
    print("ready", flush=True)
    done.wait(600)
    time.sleep(0.2)  # let the last state messages (published before the summary) land
with open(out_path, "w") as f:
    json.dump(arrivals, f)
"""


class Stamps(CycleListener):
    """Wall-clock time of each state message's cause, in the order the bus publisher numbers them."""

    def __init__(self) -> None:
        self.t: list[float] = []

    def on_trial_start(self, view) -> None:
        self.t.append(time.time())

    def on_transition(self, view, event, source, target) -> None:
        self.t.append(time.time())


def config(cell: str, attempts: int, port: int | None, paced: bool, bus: bool = True):
    world = {"type": "scripted", "script": ["success", "empty", "success"]}
    if paced:
        world.update(real_time=True, approach_s=0.004, close_s=0.002, lift_s=0.004, place_s=0.002, home_s=0.002)
    return build_config({
        "cell": {"id": cell},
        "world": world, "gripper": {"type": "scripted"}, "policy": {"type": "scripted", "fixed": True},
        "task": {"num_objects": 10, "attempts": attempts, "place": "back"},
        "cycle": {"consecutive_failures_limit": attempts + 1},
        "bus": {"enabled": bus, "listen": [], "connect": [f"tcp/127.0.0.1:{port}"] if port else [],
                "hub_fallback": False, "match_wait_s": 5.0},
        "log": {"level": "warning"},
    }, "<benchmark>")




def with_subscriber(cell: str, fn):
    """Run `fn(port)` while a subscriber process listens on `port`; its arrival times by seq."""
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "arrivals.json"
        proc = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, f"tcp/127.0.0.1:{port}", str(out), cell],
                                stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "ready"
            result = fn(port)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        arrivals = {int(k): v for k, v in json.loads(out.read_text()).items()}
    return result, arrivals


def latency(attempts: int, paced: bool) -> dict:
    stamps = Stamps()
    cell = "benchpaced" if paced else "benchburst"
    _, arrivals = with_subscriber(cell, lambda port: run_job(
        config(cell, attempts, port, paced), trials=1, listeners=[stamps], install_signals=False,
        print_table=lambda _t: None))
    ms = [(arrivals[i + 1] - t) * 1000 for i, t in enumerate(stamps.t) if (i + 1) in arrivals]
    ms.sort()
    return {"messages": len(stamps.t), "received": len(ms), "lost": len(stamps.t) - len(ms),
            "median_ms": statistics.median(ms), "p99_ms": ms[int(0.99 * (len(ms) - 1))], "max_ms": ms[-1]}


class HookTimer:
    """Wraps the bus publisher's hooks: total seconds spent in them on the runner thread."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def wrap(self, publisher) -> None:
        for name in ("on_trial_start", "on_transition", "on_attempt", "on_summary"):
            inner = getattr(publisher, name)

            def timed(*args, _inner=inner):
                start = time.perf_counter()
                try:
                    return _inner(*args)
                finally:
                    self.seconds += time.perf_counter() - start

            setattr(publisher, name, timed)


def overhead(attempts: int) -> dict:
    """Wall time per attempt, bus off and on, in one process; and the time inside the bus hooks."""
    import controller.listeners.bus as bus_module

    timer = HookTimer()
    original = bus_module.BusPublisher.on_run_start

    def start_and_wrap(self, view):
        original(self, view)
        timer.wrap(self)

    off_start = time.perf_counter()
    totals = run_job(config("benchoff", attempts, None, False, bus=False), trials=1, install_signals=False,
                     print_table=lambda _t: None)
    off = (time.perf_counter() - off_start) / totals["attempts"]
    bus_module.BusPublisher.on_run_start = start_and_wrap
    try:
        def on(port):
            t0 = time.perf_counter()
            tot = run_job(config("benchon", attempts, port, False), trials=1, install_signals=False,
                          print_table=lambda _t: None)
            return time.perf_counter() - t0, tot

        (on_total, totals_on), _ = with_subscriber("benchon", on)
    finally:
        bus_module.BusPublisher.on_run_start = original
    n = totals_on["attempts"]
    hooks = timer.seconds / n
    cycle_s = totals_on["mean_t_c_s"] + totals_on["mean_t_e_s"]
    return {"attempts": n, "wall_per_attempt_off_ms": off * 1000, "wall_per_attempt_on_ms": on_total / n * 1000,
            "bus_hooks_per_attempt_ms": hooks * 1000, "share_of_compute_cycle": hooks / (on_total / n),
            "scripted_cycle_s": cycle_s, "share_of_scripted_cycle": hooks / cycle_s}


def main() -> None:
    from controller.jobs import logs

    logs.configure("json", "error")   # the cycle's own logging is not what is measured
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--attempts", type=int, default=300, help="attempts per burst / overhead run")
    ap.add_argument("--paced-attempts", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    runs = {"burst": [], "paced": [], "overhead": []}
    for _ in range(args.repeats):
        runs["burst"].append(latency(args.attempts, paced=False))
        runs["paced"].append(latency(args.paced_attempts, paced=True))
        runs["overhead"].append(overhead(args.attempts))
    best = {k: min(v, key=lambda r: r.get("p99_ms", r.get("share_of_compute_cycle"))) for k, v in runs.items()}
    med = {k: {f: statistics.median(r[f] for r in v) for f in v[0]} for k, v in runs.items()}
    doc = {"benchmark": "bus_latency", "python": platform.python_version(), "repeats": args.repeats,
           "cpus": os.cpu_count(), "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()],
           "median_of_repeats": med, "best_of_repeats": best, "runs": runs,
           "targets": {"p99_ms": 2.0, "share_of_scripted_cycle": 0.05}}
    out = ROOT / "benchmarks" / "results" / "bus_latency.json"
    write_json(out, doc)
    for kind in ("burst", "paced"):
        m = med[kind]
        print(f"latency {kind:5s}: median {m['median_ms']:.3f} ms, p99 {m['p99_ms']:.3f} ms, max {m['max_ms']:.3f} ms,"
              f" lost {m['lost']:.0f} of {m['messages']:.0f} (median of {args.repeats})")
    o = med["overhead"]
    print(f"overhead: {o['wall_per_attempt_off_ms']:.3f} ms/attempt bus off, {o['wall_per_attempt_on_ms']:.3f} on; "
          f"bus hooks {o['bus_hooks_per_attempt_ms']:.3f} ms/attempt = {100 * o['share_of_compute_cycle']:.1f}% of "
          f"the compute-only cycle, {100 * o['share_of_scripted_cycle']:.4f}% of the scripted cycle "
          f"({o['scripted_cycle_s']:.1f} s)")
    print(f"load average {doc['load_average_1_5_15']} on {doc['cpus']} CPUs; wrote {out}")


if __name__ == "__main__":
    main()
