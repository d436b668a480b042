"""Training throughput (samples/s) and peak memory on a 5K-attempt dataset, shards streamed.

    nice -n 10 .venv/bin/python benchmarks/train_speed.py [--data DIR] [--attempts 5000] [--steps 30] [--nproc 1,2]
    nice -n 10 .venv/bin/python benchmarks/train_speed.py --paper-steps 0 --out benchmarks/results/train_speed_nproc.json

Without `--data`, a graspcell.dataset/1 directory of `--attempts` synthetic attempts with 160 px crops
(the collection's crop size at 1280x720) is written first, in a child process so that its memory does
not count. Then the `fast` network (and the `paper` one for `--paper-steps` steps) trains with the
default settings (batch 128, augmentation on, the paper's Adam schedule) for `--steps` optimiser
steps. Reported: samples/s of the training loop (data decoding and augmentation included), the
index pass's time, and the process's peak resident memory (target < 4 GiB). torch threads = cores.
Then the `fast` network again as `--nproc` processes (DDP over gloo on 127.0.0.1, as `graspcell train
--nproc N`): the same global batch and steps, the cores shared out (cores / N threads each), samples/s
of all processes together; 1 is the single-process run above, and `1_thread` the same with one
thread (the per-core reference). Writes benchmarks/results/train_speed.json
(or `--out`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from support import ROOT, write_json  # noqa: E402


def write_synthetic(path: Path, attempts: int, seed: int) -> None:
    # the tests' dataset writer (exactly the collection layout); a child process keeps its memory apart
    code = (f"import sys; sys.path.insert(0, {str(ROOT)!r}); from pathlib import Path; "
            f"from tests.fcn_data import write_dataset; "
            f"write_dataset(Path({str(path)!r}), {attempts}, crop_px=160, seed={seed}, shard_rows=500)")
    subprocess.run([sys.executable, "-c", code], check=True)


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def bench_rank(data: str, steps: int, seed: int, out: str) -> None:
    """One process of a --nproc run: the fast network for `steps` steps; rank 0 writes the figures to `out`."""
    from policies.fcn.data import DataMix
    from policies.fcn.distributed import join_group, leave_group, threads_per_process
    from policies.fcn.train import TrainSettings, train

    world = join_group()
    try:
        threads = threads_per_process(world.local_size, None)
        mix = DataMix.open([data], val_split=0.1, seed=seed)
        settings = TrainSettings(architecture="fast", epochs=1, max_steps=steps, seed=seed, threads=threads)
        t0 = time.perf_counter()
        result = train(mix, settings, progress=False, world=world)
        wall = time.perf_counter() - t0
        rss = world.gather(peak_rss_mib())
        if world.main:
            Path(out).write_text(json.dumps({
                "processes": world.size, "threads_per_process": threads, "steps": steps, "batch": settings.batch_size,
                "batch_per_process": result.extra["batch_per_process"], "samples_per_s": round(result.samples_per_s, 1),
                "wall_s_incl_validation": round(wall, 1), "peak_rss_mib_per_process": [round(r, 1) for r in rss],
                "load_avg_1min_after": round(os.getloadavg()[0], 2)}))
        world.barrier()
    finally:
        leave_group(world)


def run_processes_bench(data: Path, nproc: int, steps: int, seed: int) -> dict:
    from policies.fcn.launch import run_processes

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "figures.json"
        run_processes(bench_rank, (str(data), steps, seed, str(out)), nproc)
        return json.loads(out.read_text())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", help="an existing dataset (default: write a synthetic one)")
    ap.add_argument("--attempts", type=int, default=5000)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--paper-steps", type=int, default=3, help="0: skip the paper network")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nproc", default="1,2", help="process counts to compare on the fast network (1: the run above)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "train_speed.json"))
    args = ap.parse_args()
    counts = [int(n) for n in args.nproc.split(",") if n.strip()]

    import torch

    from policies.fcn.data import DataMix
    from policies.fcn.train import TrainSettings, train

    threads = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "synthetic-5k"
        if not args.data:
            t0 = time.perf_counter()
            write_synthetic(data, args.attempts, args.seed)
            print(f"wrote {args.attempts} synthetic attempts in {time.perf_counter() - t0:.1f} s", flush=True)
        size_mib = sum(p.stat().st_size for p in data.rglob("*.parquet")) / 2**20
        rss_start = peak_rss_mib()
        t0 = time.perf_counter()
        mix = DataMix.open([str(data)], val_split=0.1, seed=args.seed)
        index_s = time.perf_counter() - t0
        runs = {}
        for arch, steps in (("fast", args.steps), ("paper", args.paper_steps)):
            if steps <= 0:
                continue
            settings = TrainSettings(architecture=arch, epochs=1, max_steps=steps, seed=args.seed, threads=threads)
            t0 = time.perf_counter()
            result = train(mix, settings, progress=False)
            runs[arch] = {"steps": steps, "batch": settings.batch_size, "samples_per_s": round(result.samples_per_s, 1),
                          "wall_s_incl_validation": round(time.perf_counter() - t0, 1),
                          "peak_rss_mib_after": round(peak_rss_mib(), 1)}
            print(f"{arch}: {runs[arch]['samples_per_s']} samples/s over {steps} steps of 128; "
                  f"peak RSS so far {runs[arch]['peak_rss_mib_after']:.0f} MiB", flush=True)
        processes = {}
        for n in counts:
            if n == 1 and "fast" in runs:
                processes["1"] = {"processes": 1, "threads_per_process": threads, **runs["fast"],
                                  "load_avg_1min_after": round(os.getloadavg()[0], 2)}
            elif args.steps > 0:
                processes[str(n)] = run_processes_bench(data, n, args.steps, args.seed)
            else:
                continue
            print(f"fast, {n} process(es) x {processes[str(n)]['threads_per_process']} threads: "
                  f"{processes[str(n)]['samples_per_s']} samples/s", flush=True)
        if len(counts) > 1 and threads > 1 and args.steps > 0:
            # the per-core reference: N processes of 1 thread against 1 process of 1 thread is what DDP
            # adds; against 1 process of N threads, how the cores are better used
            settings = TrainSettings(architecture="fast", epochs=1, max_steps=args.steps, seed=args.seed, threads=1)
            t0 = time.perf_counter()
            result = train(mix, settings, progress=False)
            processes["1_thread"] = {"processes": 1, "threads_per_process": 1, "steps": args.steps,
                                     "batch": settings.batch_size, "samples_per_s": round(result.samples_per_s, 1),
                                     "wall_s_incl_validation": round(time.perf_counter() - t0, 1),
                                     "load_avg_1min_after": round(os.getloadavg()[0], 2)}
            print(f"fast, 1 process x 1 thread: {processes['1_thread']['samples_per_s']} samples/s", flush=True)
    out = {
        "benchmark": "train_speed", "attempts": mix.count("train") + mix.count("val"), "crop_px": mix.crop_px,
        "shards_mib": round(size_mib, 1), "index_pass_s": round(index_s, 2),
        "peak_rss_mib_before_training": round(rss_start, 1), "runs": runs, "processes": processes,
        "peak_rss_mib": round(peak_rss_mib(), 1), "under_4_gib": peak_rss_mib() < 4096,
        "torch": torch.__version__, "threads": threads, "cpus": os.cpu_count(), "python": platform.python_version(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    path = Path(args.out)
    write_json(path, out)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
