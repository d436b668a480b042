"""What the dashboard costs the cell, and how late the page is.

    .venv/bin/python benchmarks/dashboard.py [--attempts 1500] [--repeats 3] [--latency-s 20]

1. Cycle cost: attempts/s of the scripted cell (adapters return at once, 512 x 512 frames, the
   scripted policy's quality map) with the bus on and a dashboard subscribed, for: no pictures;
   frames + maps at the default 2 Hz; frames + maps at 30 Hz. Runs alternate in one command (A B C A B
   C ...) so that the machine's load falls on all of them alike; the median run of each is reported.
2. Page latency: a paced scripted cell (real-time motions, frames + maps on) and the dashboard in its
   own process, the page in headless Chromium. For each state message and each frame the page
   records when it arrived in the DOM (and the next animation frame, ~ when it was painted); the
   latency is that time minus the message's `t` (when the cell published it; one machine, one clock).

The dashboard runs as `graspcell dashboard` in another process, as it would beside a cell, and the
cells report to a zenoh hub this script holds, so the dashboard stays connected across runs.
Writes benchmarks/results/dashboard.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from controller.bus import BusSession, peer_plan  # noqa: E402
from controller.config import build_config  # noqa: E402
from controller.jobs.run import run_job  # noqa: E402
from controller.listeners.base import CycleListener  # noqa: E402

VARIANTS = {
    "no pictures": {},
    "frames + maps, 2 Hz (default)": {"publish_frames": True, "publish_maps": True},
    "frames + maps, 30 Hz": {"publish_frames": True, "publish_maps": True, "frame_rate_hz": 30},
}


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cell_config(name: str, hub: str, attempts: int, pictures: dict, *, paced: bool = False):
    world = {"type": "scripted", "script": ["success", "empty", "success", "dropped"], "frame_px": 512}
    if paced:
        world |= {"real_time": True, "approach_s": 0.08, "close_s": 0.03, "lift_s": 0.05, "place_s": 0.03,
                  "home_s": 0.03}
    return build_config({
        "cell": {"id": name},
        "world": world,
        "gripper": {"type": "scripted"},
        "policy": {"type": "scripted", "fixed": False, "quality_map": True},
        "task": {"num_objects": 10, "attempts": attempts, "place": "back"},
        "cycle": {"pin_cpu": "auto", "consecutive_failures_limit": 10},
        "bus": {"enabled": True, "listen": [], "connect": [hub], "hub_fallback": False, "match_wait_s": 0.5,
                **pictures},
    }, "<benchmark>")


def start_dashboard(hub: str) -> tuple[subprocess.Popen, str]:
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "controller.cli", "dashboard", "--listen", f"127.0.0.1:{port}",
                             "--connect", hub], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    url = proc.stdout.readline().split()[2]   # "graspcell dashboard: URL  (cells via ...)"
    return proc, url


class AttemptClock(CycleListener):
    """When each attempt ended: the rate is taken between the first and the last, so that opening the
    session and building the cell do not count."""

    def __init__(self) -> None:
        self.ends: list[float] = []

    def on_attempt(self, view, record) -> None:
        self.ends.append(time.perf_counter())

    @property
    def rate(self) -> float:
        return (len(self.ends) - 1) / (self.ends[-1] - self.ends[0])


def cycle_cost(hub: str, attempts: int, repeats: int) -> dict:
    rates: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for r in range(repeats):
        for variant, pictures in VARIANTS.items():
            cfg = cell_config(f"bench{r}", hub, attempts, pictures)
            clock = AttemptClock()
            run_job(cfg, install_signals=False, print_table=lambda _t: None, listeners=[clock])
            rates[variant].append(clock.rate)
            print(f"  {variant:32s} {rates[variant][-1]:8.1f} attempts/s", flush=True)
    base = statistics.median(rates["no pictures"])
    return {v: {"attempts_per_s_median": round(statistics.median(x), 1), "runs": [round(y, 1) for y in x],
                "vs_no_pictures": round(statistics.median(x) / base - 1, 4)} for v, x in rates.items()}


def page_latency(hub: str, url: str, seconds: float) -> dict:
    import threading

    from playwright.sync_api import sync_playwright

    from controller.commands import CommandQueue

    commands = CommandQueue()
    cfg = cell_config("paced", hub, 1_000_000, {"publish_frames": True, "publish_maps": True}, paced=True)
    runner = threading.Thread(target=run_job, args=(cfg,), daemon=True,
                              kwargs={"install_signals": False, "print_table": lambda _t: None, "commands": commands})
    runner.start()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.goto(url)
            page.wait_for_selector('[data-cell="paced"] img.frame[src]', timeout=30000)
            page.evaluate("window.graspcellTimings.length = 0")
            time.sleep(seconds)
            timings = page.evaluate("window.graspcellTimings.filter(t => t[4] !== null)")
            browser.close()
    finally:
        commands.put("stop")
        runner.join(30)
    out = {}
    for kind in ("state", "frame"):
        rows = [t for t in timings if t[0] == kind]
        applied = sorted(1000 * (t[3] - t[2]) for t in rows)
        painted = sorted(1000 * (t[4] - t[2]) for t in rows)
        out[kind] = {"n": len(rows), "to_dom_ms": _stats(applied), "to_next_paint_ms": _stats(painted)}
    return out


def _stats(ms: list[float]) -> dict:
    if not ms:
        return {}
    return {"median": round(statistics.median(ms), 2), "p95": round(ms[int(0.95 * (len(ms) - 1))], 2),
            "max": round(ms[-1], 2), "min": round(ms[0], 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--attempts", type=int, default=1500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--latency-s", type=float, default=20.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/dashboard.json"))
    args = ap.parse_args()

    from controller import logs

    logs.configure("console", "error")
    hub_port = free_port()
    hub = f"tcp/127.0.0.1:{hub_port}"
    with BusSession.open(peer_plan([hub], [], section="bus"), name="hub"):
        dashboard, url = start_dashboard(hub)
        try:
            print("cycle cost (attempts/s):", flush=True)
            cost = cycle_cost(hub, args.attempts, args.repeats)
            print("page latency:", flush=True)
            latency = page_latency(hub, url, args.latency_s)
            with urllib.request.urlopen(url + "api/cells", timeout=5) as r:
                seen = sorted(json.loads(r.read()))
        finally:
            dashboard.terminate()
            dashboard.wait(20)
    result = {
        "benchmark": "dashboard",
        "command": "python benchmarks/dashboard.py " + " ".join(sys.argv[1:]),
        "attempts_per_run": args.attempts, "repeats": args.repeats, "frame_px": 512,
        "cycle_cost": cost, "page_latency": latency, "cells_the_dashboard_saw": seen,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_avg_1m": round(os.getloadavg()[0], 2)},
        "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({"cycle_cost": cost, "page_latency": latency}, indent=2))


if __name__ == "__main__":
    main()
