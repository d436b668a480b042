"""Plot the calibration table: simulator beside the paper's real cell, one bar pair per row.

    .venv/bin/python benchmarks/plot_calibration.py \
        benchmarks/results/calibration_clutter.json benchmarks/results/calibration_single.json \
        [--extra benchmarks/results/calibration_single_papercode.json] --out docs/calibration.png

Each file is what benchmarks/calibrate.py wrote. Success rates (and rg6's collision rate on YCB)
with their 95% Wilson intervals; the paper's figure as a grey bar, the ±10-point band around it
as a shaded strip. `--extra` adds a second simulator series (e.g. the paper's-code heuristic).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def rows_of(paths: list[Path]) -> list[dict]:
    """(label, sim, ci, paper) for every row with a paper figure, clutter collisions included."""
    out = []
    for path in paths:
        for r in json.loads(path.read_text())["rows"]:
            name = f"{r['policy']} {r['gripper']}\n{r['objects'].replace('ycb_l1+ycb_l2', 'YCB')}"
            for metric in ("success", "collision"):
                if metric in r["paper"]:
                    out.append({"label": name + ("" if metric == "success" else " coll."), "sim": r[metric],
                                "ci": r[f"{metric}_ci95"], "paper": r["paper"][metric]})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path)
    ap.add_argument("--extra", type=Path, action="append", default=[], help="a second simulator series")
    ap.add_argument("--extra-label", default="sim, paper's code")
    ap.add_argument("--out", type=Path, default=Path("docs/calibration.png"))
    args = ap.parse_args()

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    rows = rows_of(args.results)
    extra = {r["label"]: r for r in rows_of(args.extra)}
    fig, ax = plt.subplots(figsize=(11, 4.2))
    width = 0.27
    extra_labelled = False
    for i, r in enumerate(rows):
        ax.fill_between([i - 0.45, i + 0.45], 100 * r["paper"] - 10, 100 * r["paper"] + 10, color="0.9", zorder=0)
        ax.bar(i - width, 100 * r["paper"], width, color="0.55", label="paper (real cell)" if i == 0 else None)
        lo, hi = r["ci"]
        ax.bar(i, 100 * r["sim"], width, color="tab:blue", label="simulator" if i == 0 else None,
               yerr=[[100 * (r["sim"] - lo)], [100 * (hi - r["sim"])]], capsize=3)
        if r["label"] in extra:
            e = extra[r["label"]]
            elo, ehi = e["ci"]
            ax.bar(i + width, 100 * e["sim"], width, color="tab:orange", capsize=3,
                   yerr=[[100 * (e["sim"] - elo)], [100 * (ehi - e["sim"])]],
                   label=None if extra_labelled else args.extra_label)
            extra_labelled = True
    ax.set_xticks(range(len(rows)), [r["label"] for r in rows], fontsize=8)
    ax.set_ylabel("% of attempts (95% Wilson interval)")
    ax.set_title("Simulated cell vs the paper's real cell (shaded: paper ± 10 points)")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_ylim(0, 100)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
