"""Collection speed and memory: attempts per minute with 1 and 2 fleet workers, peak RSS of the recorder
and of each worker, as the dataset grows.

    .venv/bin/python benchmarks/collect_speed.py                      # scripted cell, 500 and 5000 attempts
    .venv/bin/python benchmarks/collect_speed.py --world pybullet --counts 200 --workers 1 2
    .venv/bin/python benchmarks/collect_speed.py --world pybullet --counts 1000 --workers 2 \
        --compare camera.render=full,roi --out benchmarks/results/collect_speed_roi.json   # before / after

Each run is a real `graspcell collect --workers K` process (a recorder plus K spawned workers); this
script samples the RSS of the recorder and of its workers every 0.1 s with psutil, and the dataset's
row count (info.json plus the journal), from which it takes the steady rate: rows per minute from the
first row to the last (worker start-up excluded); `overall` includes start-up and shutdown. It also
reports CPU seconds per attempt of the recorder and of the workers together (start-up included):
on a shared machine those say more than the rates, which follow whatever else holds the cores.
Writes benchmarks/results/collect_speed.json.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

from support import ROOT, write_json  # noqa: E402

from policies.dataset import writer as ds  # noqa: E402

SCRIPTED = ["--set", "world.type=scripted", "--set", "policy.type=scripted", "--set", "policy.fixed=false",
            "--set", 'world.script=["success", "empty", "dropped", "collision", "success"]']


ATTEMPT_ID = re.compile(rb'"attempt":(\d+)')


def rows_now(out: Path) -> int:
    """Shards (info.json's count) plus the journal's attempts past them, without decoding the crops."""
    try:
        counted = ds.read_info(out)["counts"]["attempts"]
        journal = (out / ds.JOURNAL).read_bytes() if (out / ds.JOURNAL).exists() else b""
    except Exception:  # noqa: BLE001 - not created yet, or being replaced
        return 0
    return counted + sum(1 for m in ATTEMPT_ID.finditer(journal) if int(m.group(1)) >= counted)


def run_once(world: str, workers: int, attempts: int, seed: int, overrides: list[str] = (),
             preset: str = "2Finger-RigidSoft-5K") -> dict:
    out = Path(tempfile.mkdtemp(prefix="collect-bench-")) / "d"
    world_args = SCRIPTED if world == "scripted" else []
    cmd = [sys.executable, "-m", "controller.cli", "collect", "--preset", preset,
           "--attempts", str(attempts), "--out", str(out), "--workers", str(workers), "--no-progress",
           "--log-level", "warning", "--set", f"cell.seed={seed}", *world_args,
           *[f"--set={o}" for o in overrides]]
    samples: list[tuple[float, int]] = []
    peak = {"recorder": 0, "workers": {}}
    cpu = {"recorder": 0.0, "workers": {}}   # last seen CPU seconds (start-up included)
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    done = threading.Event()
    ticks = {"n": 0}

    def sample() -> None:
        me = psutil.Process(proc.pid)
        while not done.is_set():
            try:
                peak["recorder"] = max(peak["recorder"], me.memory_info().rss)
                t = me.cpu_times()
                cpu["recorder"] = t.user + t.system
                for child in me.children():
                    if "spawn_main" in " ".join(child.cmdline()):
                        rss = child.memory_info().rss
                        peak["workers"][child.pid] = max(peak["workers"].get(child.pid, 0), rss)
                        t = child.cpu_times()
                        cpu["workers"][child.pid] = t.user + t.system
            except psutil.Error:
                pass
            ticks["n"] += 1
            if ticks["n"] % 5 == 0:   # rows every 0.5 s, RSS every 0.1 s
                samples.append((time.perf_counter() - start, rows_now(out)))
            done.wait(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - start
    done.set()
    sampler.join()
    samples.append((wall, rows_now(out)))
    if proc.returncode != 0:
        raise SystemExit(f"collect failed ({proc.returncode}): {err.strip().splitlines()[-1] if err.strip() else ''}")
    first = next((t for t, n in samples if n > 0), None)
    last_t, last_n = next(((t, n) for t, n in reversed(samples) if n >= attempts), samples[-1])
    steady = 60.0 * (last_n - 1) / (last_t - first) if first is not None and last_t > first else None
    report = ds.read_info(out)["counts"]
    shutil.rmtree(out.parent, ignore_errors=True)
    mib = 1 << 20
    return {
        "world": world, "workers": workers, "attempts": attempts, "rows": report["attempts"],
        "wall_s": round(wall, 2), "first_row_s": round(first, 2) if first is not None else None,
        "overall_per_min": round(60.0 * attempts / wall, 1),
        "steady_per_min": round(steady, 1) if steady else None,
        # CPU seconds per attempt hardly depend on what else runs on the machine, unlike the rates
        "cpu_s_per_attempt_recorder": round(cpu["recorder"] / attempts, 4),
        "cpu_s_per_attempt_workers": round(sum(cpu["workers"].values()) / attempts, 4),
        "peak_rss_recorder_mib": round(peak["recorder"] / mib, 1),
        "peak_rss_workers_mib": sorted(round(v / mib, 1) for v in peak["workers"].values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", choices=["scripted", "pybullet"], default="scripted")
    ap.add_argument("--counts", type=int, nargs="+", default=[500, 5000])
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="passed to graspcell collect, e.g. --set camera.width=640 --set camera.height=360")
    ap.add_argument("--preset", default="2Finger-RigidSoft-5K")
    ap.add_argument("--compare", metavar="KEY=V1,V2", default=None,
                    help="every run once per value, in turn (e.g. camera.render=full,roi: before and after in one command)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "collect_speed.json"))
    args = ap.parse_args()
    variants: list[str | None] = [None]
    if args.compare:
        key, _, values = args.compare.partition("=")
        variants = [f"{key}={v}" for v in values.split(",")]
    load_at_start = [round(x, 2) for x in os.getloadavg()]
    runs = []
    for attempts in args.counts:
        for workers in args.workers:
            for variant in variants:
                r = run_once(args.world, workers, attempts, args.seed, [*args.overrides, *([variant] if variant else [])],
                             args.preset)
                r["variant"] = variant
                r["load_avg_after"] = [round(x, 2) for x in os.getloadavg()]
                runs.append(r)
                print(f"{r['world']:<9} {variant or ''} workers={workers} attempts={attempts:>5}: steady {r['steady_per_min']} /min, "
                      f"overall {r['overall_per_min']} /min (wall {r['wall_s']} s, first row {r['first_row_s']} s); "
                      f"CPU s/attempt recorder {r['cpu_s_per_attempt_recorder']}, workers {r['cpu_s_per_attempt_workers']}; "
                      f"peak RSS recorder {r['peak_rss_recorder_mib']} MiB, workers {r['peak_rss_workers_mib']} MiB",
                      flush=True)
    by = {(r["attempts"], r["workers"]): r for r in runs if r["variant"] == variants[-1]}
    scaling = {str(n): round(by[(n, 2)]["steady_per_min"] / by[(n, 1)]["steady_per_min"], 2)
               for n in args.counts if (n, 1) in by and (n, 2) in by
               and by[(n, 1)]["steady_per_min"] and by[(n, 2)]["steady_per_min"]}
    doc = {"benchmark": "collect_speed", "world": args.world, "preset": args.preset, "seed": args.seed,
           "overrides": args.overrides, "compare": args.compare, "command": " ".join(sys.argv),
           "load_avg_at_start": load_at_start,
           "cpus": os.cpu_count(),
           "load_avg_at_end": [round(x, 2) for x in os.getloadavg()], "python": platform.python_version(),
           "runs": runs, "scaling_2_over_1": scaling}
    write_json(args.out, doc)
    print(f"scaling 2 workers / 1 (steady): {scaling}; load average {doc['load_avg_at_end']}; written {args.out}")


if __name__ == "__main__":
    main()
