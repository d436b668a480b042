"""The clutter ceiling and the heuristic on the same scenes, for world variants side by side.

Each variant is a list of [world] (and other) overrides. For each one, the script runs
`graspcell eval clutter` (the paper's protocol: 10 objects, 5 trials of 20 attempts per seed) with the
`truth` policy (the simulator-only upper bound) and with the heuristic, on the same seeded scenes.
It prints a table, and writes JSON and a PNG bar plot.

    .venv/bin/python benchmarks/ceiling.py --seeds 3 1009 --out benchmarks/results/ceiling.json
    .venv/bin/python benchmarks/ceiling.py --variant "bin70=world.bin_y_m=0.70" --policies truth
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from tempfile import TemporaryDirectory

from support import ROOT, write_json  # noqa: E402

from controller.config.compose import load_config  # noqa: E402
from controller.jobs.eval import eval_clutter  # noqa: E402
from controller.jobs.logs import configure  # noqa: E402
from controller.jobs.eval_report import plot_rates  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "ceiling.json"
# the world variants measured while re-calibrating (docs/calibration.md, "The clutter ceiling"), each
# written out in full against the frozen defaults of adapters/pybullet/config.py
BEFORE = ["world.bin_y_m=0.40", "world.bin_wall_m=0.10", "world.insertion_m=0.035"]
VARIANTS = {
    "before: bin 60x40, walls 10 cm, tips 3.5 cm in": BEFORE,
    "bin 60x70": ["world.bin_wall_m=0.10", "world.insertion_m=0.035"],
    "bin 60x70, walls 5 cm": ["world.insertion_m=0.035"],
    "frozen: bin 60x70, walls 5 cm, tips 5 cm in": [],
    "... + paper's drop region": ["world.drop_x_m=0.345", "world.drop_y_m=0.45"],
    "... + 3 mm arm error": ["world.execution_error_m=0.003", "world.execution_error_rad=0.01"],
}


def policy_sets(policy: str, world_sets: list[str]) -> list[str]:
    sets = [f"policy.type={policy}", "policy.push=false"]   # the paper's protocol: grasps only
    insertion = [s for s in world_sets if s.startswith("world.insertion_m=")]
    if policy == "truth" and insertion:   # truth judges clearance at the depth the tips really go to
        sets.append("policy.insertion_m=" + insertion[0].partition("=")[2])
    return sets


def measure(name: str, world_sets: list[str], policy: str, seeds: list[int], trials: int) -> dict:
    overrides = [*world_sets, *policy_sets(policy, world_sets), f"task.trials={trials}", "bus.enabled=false"]
    cfg = load_config(None, overrides)
    with TemporaryDirectory() as tmp:
        doc = eval_clutter(cfg, out=tmp, seeds=seeds, print_table=lambda _t: None)
    t = doc["totals"]
    return {"variant": name, "policy": policy, "overrides": overrides, "seeds": seeds,
            "attempts": t["attempts"], "successes": t["successes"], "success_rate": t["success_rate"],
            "success_rate_ci95": t["success_rate_ci95"], "declutter_rate": t["declutter_rate"],
            "declutter_rate_ci95": t["declutter_rate_ci95"], "mpph": t["mpph"], "outcomes": t["outcomes"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 1009])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--policies", nargs="+", default=["truth", "heuristic"])
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=KEY=VALUE[,KEY=VALUE...]",
                    help="measure only these (default: the built-in list)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    configure("console", "error")
    variants = VARIANTS
    if args.variant:
        variants = {}
        for text in args.variant:
            name, _, sets = text.partition("=")
            variants[name] = [s for s in sets.split(",") if s]
    jobs = [(n, v, p) for n, v in variants.items() for p in args.policies]
    rows, start = [], time.monotonic()
    for i, (name, world_sets, policy) in enumerate(jobs, 1):
        rows.append(measure(name, world_sets, policy, args.seeds, args.trials))
        r = rows[-1]
        elapsed = time.monotonic() - start
        eta = elapsed / i * (len(jobs) - i)
        lo, hi = r["success_rate_ci95"]
        print(f"[{i}/{len(jobs)} {elapsed:5.0f} s, ETA {eta:4.0f} s] {name:38s} {policy:9s} "
              f"success {100 * r['success_rate']:5.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]  "
              f"declutter {100 * r['declutter_rate']:5.1f}%  MPPH {r['mpph']:5.1f}  {r['outcomes']}", flush=True)
    write_json(args.out, {"benchmark": "ceiling", "rows": rows}, indent=1)
    plot_rates(args.out.with_suffix(".png"),
               [(r["variant"], r["policy"], r["success_rate"], r["success_rate_ci95"]) for r in rows],
               title="clutter removal (omni4): the truth ceiling and the heuristic per world variant",
               ylabel="success rate")
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
