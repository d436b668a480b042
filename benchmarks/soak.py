"""Soak: `graspcell run --forever --out DIR` on the scripted cell for N attempts, in-process, sampling
the process's RSS after a warm-up and at the end; memory must stay flat (issue 13 item 2: the daemon
held every attempt record, +1.6 KiB a cycle; target < 5% RSS growth after warm-up).

    .venv/bin/python benchmarks/soak.py [--cycles 100000] [--warmup 0.1] [--out DIR]

A listener counts the finished attempts, samples RSS (psutil if installed, else /proc/self/status
VmRSS) at the end of the warm-up and at each tenth of the run, and puts `stop` on the command queue
once N attempts are done; RSS is sampled again after results.json is written (built from
attempts.jsonl). Writes benchmarks/results/soak.json.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

from support import ROOT, write_json  # noqa: E402

from controller.jobs import logs  # noqa: E402
from controller.cycle.commands import CommandQueue  # noqa: E402
from controller.config.compose import load_config  # noqa: E402
from controller.jobs.run import run_job  # noqa: E402
from controller.cycle.listener import CycleListener  # noqa: E402

try:
    import psutil
except ImportError:  # pragma: no cover - /proc instead
    psutil = None


def rss_bytes() -> int:
    if psutil is not None:
        return psutil.Process().memory_info().rss
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class Soak(CycleListener):
    def __init__(self, cycles: int, warmup: int, commands: CommandQueue):
        self.cycles, self.warmup, self.commands = cycles, warmup, commands
        self.n = 0
        self.samples: list[dict] = []
        self.start = time.perf_counter()
        step = max(1, (cycles - warmup) // 10)
        self.marks = {warmup, *range(warmup + step, cycles, step), cycles}

    def on_attempt(self, view, attempt) -> None:
        self.n += 1
        if self.n in self.marks:
            self.samples.append({"attempts": self.n, "rss_mib": rss_bytes() / 2**20,
                                 "elapsed_s": time.perf_counter() - self.start})
        if self.n == self.cycles:
            self.commands.put("stop")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100_000)
    ap.add_argument("--warmup", type=float, default=0.1, help="fraction of the cycles before the baseline sample")
    ap.add_argument("--out", type=Path, default=None, help="the run's --out (default: a temporary directory)")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results" / "soak.json")
    args = ap.parse_args()
    logs.configure("auto", "warning")
    cfg = load_config(str(ROOT / "config" / "scripted.toml"), [])
    warmup = max(1, int(args.cycles * args.warmup))
    commands = CommandQueue()
    soak = Soak(args.cycles, warmup, commands)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        t0 = time.perf_counter()
        totals = run_job(cfg, forever=True, out=out, listeners=[soak], commands=commands,
                         install_signals=False, print_table=lambda _t: None)
        wall = time.perf_counter() - t0
        after_results = rss_bytes() / 2**20
        sizes = {p.name: p.stat().st_size for p in sorted(out.iterdir())}
    base, end = soak.samples[0]["rss_mib"], soak.samples[-1]["rss_mib"]
    growth = 100 * (end - base) / base
    growth_results = 100 * (after_results - base) / base
    doc = {
        "benchmark": "soak",
        "command": "python benchmarks/soak.py " + " ".join(sys.argv[1:]),
        "python": platform.python_version(),
        "rss_source": "psutil" if psutil is not None else "/proc/self/status",
        "cycles": args.cycles, "warmup_cycles": warmup, "attempts": totals["attempts"], "trials": totals["trials"],
        "wall_s": round(wall, 1), "attempts_per_s": round(totals["attempts"] / wall, 1),
        "rss_after_warmup_mib": round(base, 2), "rss_end_mib": round(end, 2),
        "rss_growth_pct": round(growth, 2),
        "rss_after_results_mib": round(after_results, 2), "rss_growth_incl_results_pct": round(growth_results, 2),
        "bytes_per_cycle_after_warmup": round((end - base) * 2**20 / max(1, args.cycles - warmup), 1),
        "target_pct": 5.0, "ok": growth < 5.0 and growth_results < 5.0,
        "files": sizes,
        "samples": [{k: round(v, 2) if isinstance(v, float) else v for k, v in s.items()} for s in soak.samples],
    }
    write_json(args.results, doc)
    print(f"soak: {totals['attempts']} attempts in {wall:.1f} s; RSS {base:.1f} MiB after {warmup} (warm-up) -> "
          f"{end:.1f} MiB at the end ({growth:+.2f}%), {after_results:.1f} MiB after results.json "
          f"({growth_results:+.2f}%); target < 5%: {'ok' if doc['ok'] else 'FAILED'}")


if __name__ == "__main__":
    main()
