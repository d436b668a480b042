"""What the dashboard costs the cell, and how late the page is.

    .venv/bin/python benchmarks/dashboard.py [--attempts 1500] [--repeats 3] [--latency-s 20]

1. Cycle cost: attempts/s of the scripted cell (adapters return at once, 512 x 512 frames, the
   scripted policy's quality map) with the bus on and a dashboard subscribed, for: no pictures;
   frames + maps at the default 2 Hz; frames + maps at 30 Hz. Runs alternate in one command (A B C,
   B C A, C A B, ...) so that the machine's load and any order effect fall on all of them alike; the
   median run of each is reported, with its change against no pictures. With --pybullet-attempts N,
   the same on the pybullet cell of `make run` (fcn, 1280 x 720 frames), pictures at 2 Hz or none.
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

from support import ROOT, write_json  # noqa: E402

from support import free_port
from controller.bus.session import BusSession, peer_plan  # noqa: E402
from controller.config.compose import build_config  # noqa: E402
from controller.jobs.run import run_job  # noqa: E402
from controller.cycle.listener import CycleListener  # noqa: E402

VARIANTS = {
    "no pictures": {},
    "frames + maps, 2 Hz (default)": {"publish_frames": True, "publish_maps": True},
    "frames + maps, 30 Hz": {"publish_frames": True, "publish_maps": True, "frame_rate_hz": 30},
}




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
    """When each attempt ended, by the wall clock and by CPU time: the runner thread's own (this hook
    runs on it) and the whole process's (the encoder thread, zenoh's threads and the hub included).
    Taken between the first and the last attempt, so that opening the session and building the cell
    do not count. CPU time hardly depends on what else the machine runs; the wall clock does."""

    def __init__(self) -> None:
        self.first: tuple[float, float, float] | None = None
        self.last: tuple[float, float, float] | None = None
        self.n = 0

    def on_attempt(self, view, attempt) -> None:
        self.last = (time.perf_counter(), time.thread_time(), time.process_time())
        self.first = self.first or self.last
        self.n += 1

    @property
    def figures(self) -> tuple[float, float, float]:
        """(attempts/s, runner-thread CPU ms per attempt, process CPU ms per attempt)."""
        span = [b - a for a, b in zip(self.first, self.last)]
        return (self.n - 1) / span[0], 1000 * span[1] / (self.n - 1), 1000 * span[2] / (self.n - 1)


def cycle_cost(hub: str, attempts: int, repeats: int) -> dict:
    runs: dict[str, list[tuple[float, float, float]]] = {v: [] for v in VARIANTS}
    names = list(VARIANTS)
    for r in range(repeats):
        for variant in names[r % len(names):] + names[:r % len(names)]:   # each variant first in turn
            cfg = cell_config(f"bench{r}", hub, attempts, VARIANTS[variant])
            runs[variant].append(_timed_run(cfg))
            print(f"  {variant:32s} " + _line(runs[variant][-1]), flush=True)
    return _compare(runs)


def _timed_run(cfg) -> tuple[float, float, float]:
    clock = AttemptClock()
    run_job(cfg, install_signals=False, print_table=lambda _t: None, listeners=[clock])
    return clock.figures


def _line(fig: tuple[float, float, float]) -> str:
    return f"{fig[0]:8.2f} attempts/s, runner thread {fig[1]:6.3f} ms CPU/attempt, process {fig[2]:6.3f} ms CPU/attempt"


def _compare(runs: dict[str, list[tuple[float, float, float]]]) -> dict:
    """Per variant and figure: the median, the runs (in repeat order), and the change against no
    pictures as the median of each repeat's own pair (robust to the machine's load drifting)."""
    out = {}
    for variant, rows in runs.items():
        out[variant] = {}
        for i, name in enumerate(("attempts_per_s", "runner_cpu_ms_per_attempt", "process_cpu_ms_per_attempt")):
            x = [row[i] for row in rows]
            base = [row[i] for row in runs["no pictures"]]
            out[variant][name] = {"median": round(statistics.median(x), 3), "runs": [round(y, 3) for y in x],
                                  "paired_change_median": round(statistics.median(a / b - 1 for a, b in zip(x, base)), 4)}
    return out


def pybullet_cost(hub: str, attempts: int, repeats: int) -> dict:
    """The same comparison on config/default.toml (pybullet, omni4, the shipped fcn model: 1280 x 720
    frames and the network's own quality map), pictures at the default 2 Hz against none."""
    from controller.config.compose import load_config

    variants = {"no pictures": False, "frames + maps, 2 Hz (default)": True}
    runs: dict[str, list[tuple[float, float, float]]] = {v: [] for v in variants}
    names = list(variants)
    for r in range(repeats):
        for variant in names[r % 2:] + names[:r % 2]:
            on = str(variants[variant]).lower()
            cfg = load_config(None, [f"cell.id=sim{r}", f"task.attempts={attempts}", "cycle.consecutive_failures_limit=50",
                                     "bus.listen=[]", f'bus.connect=["{hub}"]', "bus.hub_fallback=false",
                                     f"bus.publish_frames={on}", f"bus.publish_maps={on}", "log.level=error"])
            runs[variant].append(_timed_run(cfg))
            print(f"  pybullet {variant:32s} " + _line(runs[variant][-1]), flush=True)
    return _compare(runs)


def encode_cost(repeats: int = 20) -> dict:
    """The encoder thread's work per picture, alone (median ms): a 1280 x 720 frame scaled to 640 and
    JPEG'd, the overlay of a map the size of the fcn's on the default bin (18 x 63 x 88) as PNG."""
    import numpy as np

    from controller.listeners import images
    from policies.base import QualityMap

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (720, 1280, 3), dtype=np.uint8)
    qmap = QualityMap(rng.random((18, 63, 88), dtype=np.float32), np.arange(300, 1004, 8.0), np.arange(100, 604, 8.0))

    def timed(fn) -> float:
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(1000 * (time.perf_counter() - start))
        return round(statistics.median(times), 2)

    small, scale = images.scaled(rgb, 640)
    return {"frame_scale_and_jpeg_ms": timed(lambda: images.jpeg(images.scaled(rgb, 640)[0], 80)),
            "map_overlay_and_png_ms": timed(lambda: images.png(images.quality_overlay(qmap, 640, 360, scale))),
            "jpeg_bytes": len(images.jpeg(small, 80)),
            "overlay_png_bytes": len(images.png(images.quality_overlay(qmap, 640, 360, scale)))}


def page_latency(hub: str, url: str, seconds: float) -> dict:
    import threading

    from playwright.sync_api import sync_playwright

    from controller.cycle.commands import CommandQueue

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
    ap.add_argument("--pybullet-attempts", type=int, default=0,
                    help="also compare on the pybullet cell, this many attempts a run (default: 0, skipped)")
    ap.add_argument("--pybullet-repeats", type=int, default=2)
    ap.add_argument("--skip-scripted", action="store_true", help="only the pybullet comparison and the latency")
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/dashboard.json"))
    args = ap.parse_args()

    from controller.jobs import logs

    logs.configure("console", "error")
    hub_port = free_port()
    hub = f"tcp/127.0.0.1:{hub_port}"
    with BusSession.open(peer_plan([hub], [], section="bus"), name="hub"):
        dashboard, url = start_dashboard(hub)
        try:
            cost = sim = None
            if not args.skip_scripted:
                print("cycle cost (attempts/s):", flush=True)
                cost = cycle_cost(hub, args.attempts, args.repeats)
            if args.pybullet_attempts:
                print("cycle cost on the pybullet cell (attempts/s):", flush=True)
                sim = pybullet_cost(hub, args.pybullet_attempts, args.pybullet_repeats)
            encoder = encode_cost()
            print("encoder per picture:", encoder, flush=True)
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
        "cycle_cost": cost, "cycle_cost_pybullet": sim, "pybullet_attempts_per_run": args.pybullet_attempts,
        "encoder_per_picture": encoder, "page_latency": latency, "cells_the_dashboard_saw": seen,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_avg_1m": round(os.getloadavg()[0], 2)},
        "when": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_json(args.out, result)
    print(json.dumps({"cycle_cost": cost, "cycle_cost_pybullet": sim, "page_latency": latency}, indent=2))


if __name__ == "__main__":
    main()
