"""A programme of steps that survives being killed: `OUT/steps.json` records every finished step
with its result, rewritten atomically after each one; `--resume` skips what is recorded. Shared by
`graspcell reproduce` (controller/experiments/reproduce.py) and `graspcell learn`
(controller/jobs/learn.py).

    log = StepLog(out / "steps.json", verb="learn", schema="graspcell.learn/1", identity={"rounds": 3})
    log.load(resume)          # BadInput: a run there without --resume, another run's identity, ...
    done = log.run(steps, cost_s={"collect": 0.35, ...})   # prints progress with elapsed and ETA

A step's `run()` may read the results of the steps before it (`log.done`): a later step's work can
depend on an earlier one's outcome (the model a round promoted), while the list of steps is fixed.

A run takes hours and imports parts of graspcell only when a step first needs them, so an edit to
the checkout it runs from would reach its later steps half-applied (a new module against an old
one already loaded). Before each step the run checks that graspcell's sources are as they were when
it started, and stops with one line where they are not; `--resume` then goes on with the new code.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from adapters.core.errors import BadInput, RunFailure
from controller.listeners.results import code_version


MAX_STEPS_BYTES = 64 << 20
"""steps.json is read whole: a bound, so that a device file or a runaway one cannot fill memory."""

SOURCE_PACKAGES = ("adapters", "controller", "policies")
"""graspcell's top-level packages, beside one another (setup.py)."""


def source_stamp(root: Path | None = None) -> dict[str, tuple[int, int]]:
    """Every source file of graspcell's packages, by path under `root`, with its size and mtime.

    stat only (a few hundred files, milliseconds): enough to see an edit, a new file or a removed one."""
    root = root or Path(__file__).resolve().parents[2]
    stamp = {}
    for package in SOURCE_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            st = path.stat()
            stamp[path.relative_to(root).as_posix()] = (st.st_size, st.st_mtime_ns)
    return stamp


def changed_sources(before: dict[str, tuple[int, int]], now: dict[str, tuple[int, int]]) -> list[str]:
    return sorted(name for name in before.keys() | now.keys() if before.get(name) != now.get(name))


@dataclass(frozen=True)
class Step:
    name: str                   # unique, a file name
    kind: str                   # what its cost is estimated by (a key of `cost_s`)
    work: float                 # estimated units (attempts, training samples x epochs)
    run: Callable[[], dict[str, Any]]


class StepLog:
    def __init__(self, path: Path, *, verb: str, schema: str, identity: dict[str, Any],
                 echo: Callable[[str], None] = print,
                 sources: Callable[[], dict[str, tuple[int, int]]] = source_stamp):
        self.path, self.verb, self.schema, self.identity, self.echo = path, verb, schema, identity, echo
        self.sources = sources
        self.done: dict[str, Any] = {}

    def load(self, resume: bool) -> None:
        out = self.path.parent
        if self.path.exists():
            if not resume:
                raise BadInput(f"--out {out}: holds a {self.verb} run ({self.path.name}); add --resume to "
                               "continue it, or choose another directory")
            from adapters.core.files import read_regular

            try:
                doc = json.loads(read_regular(self.path, MAX_STEPS_BYTES, BadInput, "--out").decode("utf-8"))
            except (OSError, ValueError, RecursionError) as exc:   # ValueError: JSON, UTF-8
                raise BadInput(f"--out {out}: {self.path.name} is unreadable ({exc}); cannot resume") from None
            if not isinstance(doc, dict) or doc.get("schema", self.schema) != self.schema:
                raise BadInput(f"--out {out}: {self.path.name} is not a {self.verb} run's ({self.schema})")
            for key, value in self.identity.items():
                if doc.get(key) != value:
                    raise BadInput(f"--{key.replace('_', '-')} {value}: the run in {out} is --{key.replace('_', '-')} "
                                   f"{doc.get(key)}; resume it with that {key.replace('_', ' ')}")
            steps = doc.get("steps", {})
            if not isinstance(steps, dict):
                raise BadInput(f"--out {out}: {self.path.name} has no steps table; cannot resume")
            self.done = steps
        elif resume and out.exists() and any(out.iterdir()):
            raise BadInput(f"--out {out}: --resume, but no {self.path.name} there; not a {self.verb} run")

    def save(self) -> None:
        doc = {"schema": self.schema, **self.identity, "code_version": code_version(), "steps": self.done}
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, self.path)

    def run(self, steps: list[Step], cost_s: dict[str, float]) -> dict[str, Any]:
        names = [st.name for st in steps]
        if len(set(names)) != len(names):
            raise AssertionError(f"{self.verb}: step names repeat: {names}")
        total = sum(cost_s[st.kind] * st.work for st in steps)
        todo = [st for st in steps if st.name not in self.done]
        self.echo(f"{self.verb}: {len(steps)} steps, {len(steps) - len(todo)} done before; out {self.path.parent}")
        estimated_done = sum(cost_s[st.kind] * st.work for st in steps if st.name in self.done)
        start = time.monotonic()
        estimated_now = 0.0
        sources = self.sources()
        for i, st in enumerate(steps, 1):
            if st.name in self.done:
                continue
            self.check_sources(sources, st.name)
            self.echo(f"[{i}/{len(steps)}] {st.name} ...")
            t0 = time.monotonic()
            result = st.run()
            seconds = time.monotonic() - t0
            self.done[st.name] = {"kind": st.kind, "seconds": round(seconds, 1), "result": result}
            self.save()
            estimated_now += cost_s[st.kind] * st.work
            elapsed = time.monotonic() - start
            rate = elapsed / estimated_now if estimated_now else 1.0
            eta = (total - estimated_done - estimated_now) * rate
            self.echo(f"[{i}/{len(steps)}] {st.name}: done in {seconds:.0f} s; elapsed {clock(elapsed)}, "
                      f"ETA {clock(eta)}")
        return self.done

    def check_sources(self, at_start: dict[str, tuple[int, int]], step: str) -> None:
        changed = changed_sources(at_start, self.sources())
        if changed:
            more = f" and {len(changed) - 3} more" if len(changed) > 3 else ""
            raise RunFailure(f"{self.verb}: graspcell's code changed under this run ({', '.join(changed[:3])}{more}) "
                             f"before step {step}; the steps done are kept in {self.path}: run it again with "
                             "--resume to go on with the new code")


def clock(seconds: float) -> str:
    seconds = max(0, int(seconds))
    return f"{seconds // 60}:{seconds % 60:02d}"
