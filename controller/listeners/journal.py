"""Appends each finished attempt to `DIR/attempts.jsonl` as it happens: one JSON object a line,
flushed before the cycle goes on, so a run killed at any moment (even `kill -9`) keeps every attempt
it finished; each finished trial's final summary likewise to `DIR/trials.jsonl`. `graspcell run --out DIR` builds `results.json`'s `attempts` from this file at the end
(controller/listeners/results.py `iter_journal`), so the daemon holds only running tallies in memory.

    journal = AttemptJournal(out_dir)          # opens DIR/attempts.jsonl and DIR/trials.jsonl
    runner = Runner(cell, [journal], scoreboard=Scoreboard(keep_records=False, keep_summaries=False))
    ...
    journal.close()

The files are the run's: those of a finished run in DIR (its results.json holds them) are replaced
when the run starts. Those of a run that was cut short (no results.json as new as its files:
a kill -9, a crash) are kept, renamed attempts.cut-K.jsonl and trials.cut-K.jsonl (K = 1, 2, ...), so
a daemon a supervisor restarts into its --out never wipes what the killed one kept.

One run per --out: the journal takes an exclusive lock on DIR/.lock (flock, let go by the kernel when
the process dies) before it renames or opens anything, and a second run into DIR is refused at start
(BadInput, exit 2). The files it writes must be its own: a symlink, FIFO or directory in place of one
is refused at start, and they are opened with O_NOFOLLOW. A line that cannot be written whole (a
full disk) is cut back off the file, so the file keeps only whole lines, and the run stops with one
line (RunFailure) naming the file and what it holds.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import stat
from pathlib import Path
from typing import Any

import structlog

from adapters.core.errors import BadInput, RunFailure
from controller.cycle.listener import CycleListener, CycleView
from controller.cycle.records import Attempt, PushAttempt
from controller.listeners.results import jsonable

log = structlog.get_logger("graspcell.run")

JOURNAL_NAME = "attempts.jsonl"
TRIALS_NAME = "trials.jsonl"
RESULTS_NAME = "results.json"   # controller/listeners/results.py writes it, after the journal is closed
LOCK_NAME = ".lock"
OWN_FILES = (JOURNAL_NAME, TRIALS_NAME, RESULTS_NAME, "results.md")


class AttemptJournal(CycleListener):
    def __init__(self, out_dir: str | Path):
        out = Path(out_dir)
        self.path = out / JOURNAL_NAME
        self.trials_path = out / TRIALS_NAME
        self._lock = lock_out_dir(out)
        try:
            for name in OWN_FILES:
                check_own_file(out / name)
            keep_cut_short(out)
            self._file = _open_new(self.path)
            self._trials = _open_new(self.trials_path)
        except BaseException:
            self.release()
            raise
        self.lines = 0

    def on_attempt(self, view: CycleView, attempt: Attempt) -> None:
        _append(self._file, self.path, attempt.json, f"attempt {attempt.number}", self.lines)
        self.lines += 1

    def on_push(self, view: CycleView, push: PushAttempt) -> None:
        _append(self._file, self.path, push.json, f"push {push.number}", self.lines)
        self.lines += 1

    def on_summary(self, view: CycleView, summary: dict[str, Any]) -> None:
        if summary["done"]:
            _append(self._trials, self.trials_path, summary, f"trial {summary.get('trial')}'s summary", None)

    def close(self) -> None:
        for f in (self._file, self._trials):
            if not f.closed:
                f.close()

    def release(self) -> None:
        """Let go of DIR/.lock (after results.json is written); safe to call twice."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None


def lock_out_dir(out: Path) -> int:
    """An exclusive flock on out/.lock, as a descriptor to close; BadInput when another process holds it."""
    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise BadInput(f"--out {out}: cannot open its lock file {path}: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        os.close(fd)
        raise BadInput(f"--out {out}: another graspcell run is writing into it" + (f" (pid {holder})" if holder else "")
                       + "; one run per --out: stop it first, or choose another directory") from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def check_own_file(path: Path) -> None:
    """BadInput unless `path` is absent or a regular file (not a symlink: graspcell would write through it)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISREG(st.st_mode):
        return
    kind = ("a symlink" if stat.S_ISLNK(st.st_mode) else "a directory" if stat.S_ISDIR(st.st_mode)
            else "a FIFO" if stat.S_ISFIFO(st.st_mode) else "not a regular file")
    raise BadInput(f"{path}: is {kind}; graspcell writes only regular files of its own into --out: "
                   "remove it or choose another directory")


def _open_new(path: Path):
    """`path` emptied or created, unbuffered, never through a symlink (O_NOFOLLOW)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    return os.fdopen(fd, "wb", buffering=0)


def keep_cut_short(out_dir: Path) -> int | None:
    """Renames the journal files of a run in `out_dir` that ended without its results.json (killed or
    crashed) to attempts.cut-K.jsonl / trials.cut-K.jsonl; returns K, or None when there was nothing to
    keep (no such files, empty ones, or a finished run's: results.json written after both)."""
    names = (JOURNAL_NAME, TRIALS_NAME)
    found = {name: (out_dir / name).stat() for name in names if (out_dir / name).exists()}
    if not any(st.st_size for st in found.values()):
        return None
    results = out_dir / RESULTS_NAME
    # results.json is written after the journal is closed; timestamps only move on between two runs
    if results.exists() and all(results.stat().st_mtime_ns >= st.st_mtime_ns for st in found.values()):
        return None
    k = 1
    while any((out_dir / _cut(name, k)).exists() for name in names):
        k += 1
    for name in found:
        (out_dir / name).rename(out_dir / _cut(name, k))
    log.warning("the last run in this --out ended without its results (killed?); its files are kept",
                kept=[str(out_dir / _cut(name, k)) for name in found])
    return k


def _cut(name: str, k: int) -> str:
    """attempts.jsonl -> attempts.cut-K.jsonl"""
    stem, _, ext = name.partition(".")
    return f"{stem}.cut-{k}.{ext}"


def _append(f, path: Path, record: dict[str, Any], what: str, kept: int | None) -> None:
    """One line, written whole with os.write (a kill leaves whole lines); a write the disk cannot take
    is cut back off the file and stops the run with one line."""
    line = (json.dumps(record, default=jsonable, separators=(",", ":")) + "\n").encode("utf-8")
    fd = f.fileno()
    start = os.lseek(fd, 0, os.SEEK_END)
    try:
        done = 0
        while done < len(line):
            done += os.write(fd, line[done:])
    except OSError as exc:
        try:
            os.ftruncate(fd, start)   # no torn line: the file ends with its last whole record
        except OSError:
            pass
        reason = {errno.ENOSPC: "the disk is full", errno.EFBIG: "the file is too large for its file system or limit",
                  errno.EDQUOT: "the disk quota is spent"}.get(exc.errno, exc.strerror or str(exc))
        held = f"; the {kept} attempts before it are kept there" if kept is not None else ""
        raise RunFailure(f"{path}: cannot write {what}: {reason}{held}; the run stops") from None
