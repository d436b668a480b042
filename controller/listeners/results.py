"""`results.json` (graspcell.results/1), its Markdown twin, and the summary table printed at the end."""

from __future__ import annotations

import errno
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any, Iterator

from controller import __version__
from adapters.core.errors import BadInput, RunFailure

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


def write_results(out: Path, document: dict[str, Any], table: str, attempts_from: Path | None = None,
                  trials_from: Path | None = None) -> Path:
    """Writes results.json and results.md. With `attempts_from` (an attempts.jsonl), the document's
    `attempts` are that file's records, read and written one at a time (the text is the same as with
    the list in `document`), so that a long run's results never lie in memory whole; `trials_from`
    (a trials.jsonl), its `trials` likewise. A journal of more than `ATTEMPTS_INLINE_MAX` attempts is
    named instead (`attempts_file`, relative to `out`), its records not copied."""
    target = out / "results.json"
    tmp = target.with_suffix(".json.tmp")
    try:
        streamed = {"trials": iter_journal(trials_from)} if trials_from is not None else {}
        if attempts_from is not None:
            if _records_in(attempts_from) > ATTEMPTS_INLINE_MAX:
                # a long run's attempts stay in their journal (the contract's `attempts_file`): 33 s of a
                # scripted --forever run had put 19.6 MB of them into results.json beside the 11.5 MB journal
                document = {**{k: v for k, v in document.items() if k != "attempts"},
                            "attempts_file": _relative(attempts_from, out)}
            else:
                streamed["attempts"] = iter_journal(attempts_from)
        if streamed:
            _write_streamed(tmp, document, streamed)
        else:
            with _create(tmp) as f:
                f.write(json.dumps(document, indent=2, default=jsonable) + "\n")
        os.replace(tmp, target)  # a crash leaves the old file or the new one, never half of one
        md = out / ".results.md.tmp"
        with _create(md) as f:
            f.write(table + "\n")
        os.replace(md, out / "results.md")
    except OSError as exc:
        for leftover in (tmp, out / ".results.md.tmp"):
            try:
                leftover.unlink()
            except OSError:
                pass
        reason = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        kept = f"; every attempt is kept in {attempts_from}" if attempts_from is not None else ""
        raise RunFailure(f"{target}: cannot write the results: {reason}{kept}") from None
    return target


ATTEMPTS_INLINE_MAX = 10_000
"""Above this many attempts, results.json names the journal (`attempts_file`) instead of listing them."""


def _records_in(path: Path) -> int:
    """Whole lines of a journal (a last line cut short is not a record), counted without parsing."""
    n = 0
    with open(path, "rb") as f:
        for line in f:
            n += line.endswith(b"\n") and bool(line.strip())
    return n


def _relative(path: Path, out: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(out).resolve()))
    except ValueError:
        return str(path)


def iter_journal(path: Path) -> Iterator[dict[str, Any]]:
    """The records of an attempts.jsonl, one at a time; a last line without its newline (a write cut
    short by a kill) is not a record and is left out."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            if not line.endswith("\n"):
                break
            if line.strip():
                yield json.loads(line)


def _write_streamed(path: Path, document: dict[str, Any], streamed: dict[str, Iterator[dict[str, Any]]]) -> None:
    """`json.dumps({**document, name: [...], ...}, indent=2)`, each of `streamed`'s lists written as
    it is read, after the rest of the document and in `streamed`'s order."""
    head = {k: v for k, v in document.items() if k not in streamed}
    text = json.dumps(head, indent=2, default=jsonable)
    with _create(path) as f:
        f.write(text[:-2] if head else "{")   # text ends with "\n}"
        sep = "," if head else ""
        for name, items in streamed.items():
            f.write(f"{sep}\n  {json.dumps(name)}: [")
            sep = ","
            first = True
            for record in items:
                body = json.dumps(record, indent=2, default=jsonable).replace("\n", "\n    ")
                f.write(("\n    " if first else ",\n    ") + body)
                first = False
            f.write("]" if first else "\n  ]")
        f.write("\n}\n")


def _create(path: Path):
    """A new text file at `path` (a file or link already there is removed first, never written through)."""
    try:
        path.unlink()
    except FileNotFoundError:
        pass
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    return os.fdopen(fd, "w", encoding="utf-8")


def jsonable(value: Any) -> Any:
    """`json.dumps(default=...)` for what records hold: numpy values and enums."""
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
        ("MPPH (pushes' time included)" if totals.get("pushes") else "MPPH", f"{totals['mpph']:.1f}"),
    ]
    if "declutter_rate" in totals:
        rows.append(("declutter rate", f"{100 * totals['declutter_rate']:.1f}% "
                                       f"({totals['objects_removed']}/{totals['objects_placed']})"))
    if totals.get("trials"):
        rows.append(("trials ending bin_clear", f"{totals.get('trials_bin_clear', 0)}/{totals['trials']}"))
    if totals.get("outcomes"):
        rows.append(("outcomes", ", ".join(f"{k} {v}" for k, v in sorted(totals["outcomes"].items()))))
    if totals.get("pushes"):
        rows.append(("pushes", f"{totals['pushes']} (" + ", ".join(
            f"{k} {v}" for k, v in sorted(totals.get("push_outcomes", {}).items())) + ")"))
    width = max(len(r[0]) for r in rows)
    lines = [f"### {title}", "", f"| {'figure'.ljust(width)} | value |", f"|{'-' * (width + 2)}|-------|"]
    lines += [f"| {name.ljust(width)} | {value} |" for name, value in rows]
    return "\n".join(lines)
