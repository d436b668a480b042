"""The figures of `graspcell eval`: per-object, per-level and per-seed rates, their Markdown tables
and PNG plots.

In a single-object test every object is owed `attempts_per_object` attempts. One the cycle never
made (the policy found no grasp, faults ended the trial) counts as a failed attempt with outcome
`not_attempted`, as a person running the paper's test would count it; `attempted` says how many
were really made, and t_c, t_e and MPPH are over those.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import structlog

from controller.cycle.metrics import totals, wilson
from controller.listeners.results import format_pct

log = structlog.get_logger("graspcell.eval")

#: how the paper names the levels of its YCB sets; any other set is its own level
LEVELS = {"ycb_l1": "Level-1", "ycb_l2": "Level-2"}


def level_of(object_spec: str) -> str:
    """`ycb_l1:tennis_ball` -> `Level-1`; `toys:bear` -> `toys`."""
    name = object_spec.partition(":")[0]
    return LEVELS.get(name, name)


def scheduled_block(records: list[dict[str, Any]], not_attempted: int = 0) -> dict[str, Any]:
    """Totals over attempt records, with `not_attempted` owed attempts counted as failures."""
    t = totals(records)
    n = t["attempts"] + not_attempted
    k = t["successes"]
    outcomes = dict(t["outcomes"])
    if not_attempted:
        outcomes["not_attempted"] = not_attempted
    return {
        **t,
        "attempts": n,
        "attempted": t["attempts"],
        "not_attempted": not_attempted,
        "failures": n - k,
        "success_rate": k / n if n else 0.0,
        "success_rate_ci95": list(wilson(k, n)),
        "outcomes": outcomes,
    }


def group_runs(runs: list[dict[str, Any]], records: list[dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    """A block per value of `key` (`object`, `level`, `seed`) over the single-object runs."""
    groups: dict[str, tuple[list, int]] = {}
    for run in runs:
        name = str(run[key])
        recs, missing = groups.get(name, ([], 0))
        groups[name] = (recs, missing + run["not_attempted"])
    for rec in records:
        groups[str(rec[key])][0].append(rec)
    out = {}
    for name, (recs, missing) in groups.items():
        block = scheduled_block(recs, missing)
        if key == "object":
            block["level"] = level_of(name)
        out[name] = block
    return out


# ---------------------------------------------------------------- tables


def _row(name: str, b: dict[str, Any], extra: str = "") -> str:
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(b["outcomes"].items()))
    return (f"| {name} |{extra} {b['successes']}/{b['attempts']} | {format_pct(b['success_rate'], b['success_rate_ci95'])} "
            f"| {b['mean_t_c_s'] * 1000:.1f} | {b['mean_t_e_s']:.2f} | {outcomes} |")


def single_table(doc: dict[str, Any]) -> str:
    p = doc["protocol"]
    lines = [
        f"### graspcell eval single — {p['objects']}, {p['attempts_per_object']} attempts per object, "
        f"seeds {', '.join(map(str, p['seeds']))}",
        "",
        f"gripper {doc['config']['gripper']['type']}, policy {doc['config']['policy']['type']}, "
        f"world {doc['config']['world']['type']}; rates with 95% Wilson intervals",
        "",
        "| level | successes | success rate | mean t_c (ms) | mean t_e (s) | outcomes |",
        "|---|---|---|---|---|---|",
    ]
    lines += [_row(name, b) for name, b in doc["per_level"].items()]
    lines.append(_row("all", doc["totals"]))
    lines += ["", "| object | level | successes | success rate | mean t_c (ms) | mean t_e (s) | outcomes |",
              "|---|---|---|---|---|---|---|"]
    lines += [_row(name, b, f" {b['level']} |") for name, b in doc["per_object"].items()]
    if len(doc.get("per_seed", {})) > 1:
        lines += ["", "| seed | successes | success rate | mean t_c (ms) | mean t_e (s) | outcomes |",
                  "|---|---|---|---|---|---|"]
        lines += [_row(name, b) for name, b in doc["per_seed"].items()]
    return "\n".join(lines)


def clutter_table(doc: dict[str, Any]) -> str:
    p, t = doc["protocol"], doc["totals"]
    lines = [
        f"### graspcell eval clutter — {p['objects']}, {p['num_objects']} objects, {p['trials']} trials "
        f"x {p['attempts']} attempts, seeds {', '.join(map(str, p['seeds']))}",
        "",
        f"gripper {doc['config']['gripper']['type']}, policy {doc['config']['policy']['type']}, "
        f"world {doc['config']['world']['type']}; rates with 95% Wilson intervals",
        "",
        "| seed | trial | successes | success rate | declutter | pushes | end |",
        "|---|---|---|---|---|---|---|",
    ]
    for tr in doc["trials"]:
        # pushes are no attempts: `successes/attempts` counts grasps, the pushes column the pushes
        lines.append(f"| {tr['seed']} | {tr['trial']} | {tr['successes']}/{tr['attempts']} "
                     f"| {format_pct(tr['success_rate'], tr['success_rate_ci95'])} "
                     f"| {tr['objects_removed']}/{tr['objects_placed']} | {tr.get('pushes') or 0} | {tr['reason']} |")
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(t["outcomes"].items()))
    push_outcomes = ", ".join(f"{k} {v}" for k, v in sorted((t.get("push_outcomes") or {}).items()))
    ended = len(doc["trials"])
    clear = t.get("trials_bin_clear", sum(tr.get("reason") == "bin_clear" for tr in doc["trials"]))
    lines += [
        "",
        "| figure | value |", "|---|---|",
        f"| attempts | {t['attempts']} |",
        f"| success rate | {format_pct(t['success_rate'], t['success_rate_ci95'])} |",
        f"| declutter rate | {format_pct(t['declutter_rate'], t['declutter_rate_ci95'])} "
        f"({t['objects_removed']}/{t['objects_placed']}) |",
        f"| mean t_c | {t['mean_t_c_s'] * 1000:.1f} ms |",
        f"| mean t_e | {t['mean_t_e_s']:.2f} s |",
        f"| MPPH | {t['mpph']:.1f} |",
        f"| outcomes | {outcomes} |",
        f"| pushes | {t.get('pushes') or 0}" + (f" ({push_outcomes})" if push_outcomes else "") + " |",
        f"| trials ending bin_clear | {clear}/{ended} |",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------- plots


def pyplot(path: Path):
    """matplotlib.pyplot on the file-only Agg backend, or None (said in the log, naming the plot
    `path` not drawn) where matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)  # files only; never a display
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("no plot: matplotlib is not installed", path=str(path))
        return None
    return plt


def plot_rates(path: Path, bars: Iterable[tuple[str, str, float, list[float]]], title: str,
               ylabel: str = "success rate") -> Path | None:
    """A bar per (label, group, rate, ci95), coloured by group, with the interval as error bars.
    Returns None (and says so in the log) where matplotlib is not installed."""
    plt = pyplot(path)
    if plt is None:
        return None
    bars = list(bars)
    groups = list(dict.fromkeys(g for _, g, _, _ in bars))
    colours = {g: f"C{i}" for i, g in enumerate(groups)}
    fig, ax = plt.subplots(figsize=(max(4.0, 0.45 * len(bars) + 1.5), 4.0), layout="constrained")
    xs = range(len(bars))
    rates = [100 * r for _, _, r, _ in bars]
    errors = [[100 * (r - ci[0]) for _, _, r, ci in bars], [100 * (ci[1] - r) for _, _, r, ci in bars]]
    ax.bar(xs, rates, color=[colours[g] for _, g, _, _ in bars], yerr=errors, capsize=3)
    ax.set_xticks(list(xs), [label for label, _, _, _ in bars], rotation=60, ha="right", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel(f"{ylabel} (%), 95% Wilson")
    ax.set_title(title, fontsize=10)
    if len(groups) > 1:
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=colours[g], label=g) for g in groups], fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


RATE_KEYS = ("attempts", "successes", "success_rate", "success_rate_ci95", "mean_t_c_s", "mean_t_e_s", "mpph",
             "outcomes", "objects_placed", "objects_removed", "declutter_rate", "declutter_rate_ci95", "trials")


def rates_of(block: dict[str, Any]) -> dict[str, Any]:
    """The figures of an evaluation's totals block that a programme's step records (reproduce, learn)."""
    return {k: block[k] for k in RATE_KEYS if k in block}
