"""What `[policy] min_score` trades: success per attempt against the share of the bin cleared.

For each threshold, the script runs `graspcell eval clutter` (the paper's protocol: 10 objects, 5
trials of 20 attempts per seed, omni4) with the learned policy of config/default.toml, and the
`truth` ceiling and the heuristic on the same scenes. A higher threshold ends a trial (`no_grasp`)
as soon as the network rates no grasp at least that likely to succeed: fewer wasted attempts, more
objects left behind. It prints a table, and writes JSON and a PNG of both rates against the threshold.

    .venv/bin/python benchmarks/min_score.py --seeds 2000 2100 2200 2300 2400 2500 2600 2700 \\
        --out benchmarks/results/min_score.json
    .venv/bin/python benchmarks/min_score.py --thresholds 0 0.5 --jobs 1 --set policy.model=models/M.safetensors

The default seeds are a selection set kept apart from the scenes the figures in docs/results.md are
reported on (3, 1009, 5000, 7000) and from the collection scenes (cell seeds 2 and 300 onwards).
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from support import ROOT, write_json  # noqa: E402

from ceiling import measure  # noqa: E402
from controller.jobs.logs import configure  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "min_score.json"
SELECTION_SEEDS = [2000, 2100, 2200, 2300, 2400, 2500, 2600, 2700]


def _row(job: tuple[str, list[str], str, list[int], int]) -> dict:
    configure("console", "error")
    return measure(*job)


def plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learned = sorted((r for r in rows if r["min_score"] is not None), key=lambda r: r["min_score"])
    x = [r["min_score"] for r in learned]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for key, colour, label in (("success_rate", "tab:blue", "success per attempt"),
                               ("declutter_rate", "tab:orange", "declutter (objects removed)")):
        y = [100 * r[key] for r in learned]
        lo = [100 * r[key + "_ci95"][0] for r in learned]
        hi = [100 * r[key + "_ci95"][1] for r in learned]
        ax.plot(x, y, "o-", color=colour, label=f"fcn: {label}")
        ax.fill_between(x, lo, hi, color=colour, alpha=0.15)
    for r in rows:
        if r["min_score"] is None:
            style = "--" if r["policy"] == "truth" else ":"
            ax.axhline(100 * r["success_rate"], color="tab:blue", ls=style, lw=1)
            ax.axhline(100 * r["declutter_rate"], color="tab:orange", ls=style, lw=1)
            ax.text(x[-1], 100 * r["success_rate"], f" {r['policy']} success", va="center", fontsize=8)
    ax.set_xlabel("[policy] min_score")
    ax.set_ylabel("%  (95% Wilson band)")
    ax.set_title("clutter removal, omni4: what min_score trades (dashed truth, dotted heuristic)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=SELECTION_SEEDS)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.0, 0.3, 0.5, 0.6, 0.7, 0.8])
    ap.add_argument("--baselines", nargs="*", default=["truth", "heuristic"])
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for the learned rows (e.g. policy.model=...)")
    ap.add_argument("--jobs", type=int, default=2, help="evaluations at once (one core each)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    configure("console", "error")
    learned = [(f"min_score {t:g}", [*args.sets, f"policy.min_score={t:g}", "policy.threads=1"], "fcn",
                args.seeds, args.trials) for t in args.thresholds]
    baselines = [(p, [], p, args.seeds, args.trials) for p in args.baselines]
    jobs = learned + baselines
    rows: list[dict] = []
    start = time.monotonic()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for i, row in enumerate(pool.map(_row, jobs), 1):
            spec = jobs[i - 1]
            row["min_score"] = args.thresholds[i - 1] if spec[2] == "fcn" else None
            rows.append(row)
            elapsed = time.monotonic() - start
            lo, hi = row["success_rate_ci95"]
            print(f"[{i}/{len(jobs)} {elapsed:5.0f} s, ETA {elapsed / i * (len(jobs) - i):4.0f} s] "
                  f"{spec[0]:15s} attempts {row['attempts']:4d}  success {100 * row['success_rate']:5.1f}% "
                  f"[{100 * lo:.1f}, {100 * hi:.1f}]  declutter {100 * row['declutter_rate']:5.1f}%  "
                  f"MPPH {row['mpph']:5.1f}", flush=True)
    write_json(args.out, {"benchmark": "min_score", "seeds": args.seeds, "rows": rows}, indent=1)
    plot(args.out.with_suffix(".png"), rows)
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
