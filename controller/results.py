"""`results.json` (graspcell.results/1), its Markdown twin, and the summary table printed at the end."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

from controller import __version__
from adapters.core.errors import BadInput

RESULTS_SCHEMA = "graspcell.results/1"


def code_version() -> str:
    """Package version plus the git commit of the tree it runs from, when there is one."""
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", ""
    return f"{__version__}+{commit}{'.dirty' if dirty else ''}" if commit else __version__


def results_document(config: dict[str, Any], totals: dict[str, Any], attempts: list[dict[str, Any]],
                     **sections: Any) -> dict[str, Any]:
    return {
        "schema": RESULTS_SCHEMA,
        "code_version": code_version(),
        "python": platform.python_version(),
        "config": config,
        "totals": totals,
        **sections,
        "attempts": attempts,
    }


def prepare_out_dir(out: str | Path) -> Path:
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"--out {out}: cannot create the directory: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise BadInput(f"--out {out}: the directory is not writable")
    return path


def write_results(out: Path, document: dict[str, Any], table: str) -> Path:
    target = out / "results.json"
    tmp = target.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(document, indent=2, default=_jsonable) + "\n", encoding="utf-8")
    os.replace(tmp, target)  # a crash leaves the old file or the new one, never half of one
    (out / "results.md").write_text(table + "\n", encoding="utf-8")
    return target


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "value"):
        return value.value
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def format_pct(rate: float, ci: list[float] | tuple[float, float]) -> str:
    return f"{100 * rate:.1f}% [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def summary_table(totals: dict[str, Any], title: str = "graspcell run") -> str:
    """A Markdown table of the run's figures; readable as plain text too."""
    rows = [
        ("trials", str(totals.get("trials", ""))),
        ("attempts", str(totals["attempts"])),
        ("successes", str(totals["successes"])),
        ("success rate (95% Wilson)", format_pct(totals["success_rate"], totals["success_rate_ci95"])),
        ("mean t_c", f"{totals['mean_t_c_s'] * 1000:.2f} ms"),
        ("mean t_e", f"{totals['mean_t_e_s']:.2f} s"),
        ("MPPH", f"{totals['mpph']:.1f}"),
    ]
    if "declutter_rate" in totals:
        rows.append(("declutter rate", f"{100 * totals['declutter_rate']:.1f}% "
                                       f"({totals['objects_removed']}/{totals['objects_placed']})"))
    if totals.get("outcomes"):
        rows.append(("outcomes", ", ".join(f"{k} {v}" for k, v in sorted(totals["outcomes"].items()))))
    width = max(len(r[0]) for r in rows)
    lines = [f"### {title}", "", f"| {'figure'.ljust(width)} | value |", f"|{'-' * (width + 2)}|-------|"]
    lines += [f"| {name.ljust(width)} | {value} |" for name, value in rows]
    return "\n".join(lines)
