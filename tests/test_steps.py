"""The step log of `reproduce` and `learn` (controller/jobs/steps.py): a run stops, with one line and
its finished steps kept, when graspcell's sources change under it, and --resume goes on from there."""

from __future__ import annotations

import json
import os

import pytest

from adapters.core.errors import RunFailure
from controller.jobs.steps import Step, StepLog, changed_sources, source_stamp


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def test_source_stamp_sees_an_edit_a_new_file_and_a_removed_one(tmp_path):
    write(tmp_path / "controller" / "a.py", "A = 1\n")
    write(tmp_path / "policies" / "fcn" / "b.py", "B = 1\n")
    write(tmp_path / "adapters" / "notes.txt", "not a source\n")
    before = source_stamp(tmp_path)
    assert sorted(before) == ["controller/a.py", "policies/fcn/b.py"]
    assert changed_sources(before, source_stamp(tmp_path)) == []

    write(tmp_path / "controller" / "a.py", "A = 22\n")
    write(tmp_path / "adapters" / "c.py", "C = 1\n")
    (tmp_path / "policies" / "fcn" / "b.py").unlink()
    assert changed_sources(before, source_stamp(tmp_path)) == ["adapters/c.py", "controller/a.py",
                                                              "policies/fcn/b.py"]


def test_source_stamp_sees_a_same_size_edit_by_its_mtime(tmp_path):
    path = tmp_path / "controller" / "a.py"
    write(path, "A = 1\n")
    before = source_stamp(tmp_path)
    write(path, "A = 2\n")
    os.utime(path, ns=(before["controller/a.py"][1] + 10**9,) * 2)
    assert changed_sources(before, source_stamp(tmp_path)) == ["controller/a.py"]


def test_the_repository_stamp_holds_graspcell_sources():
    stamp = source_stamp()
    assert "controller/jobs/steps.py" in stamp and "policies/base.py" in stamp
    assert all(name.split("/")[0] in ("adapters", "controller", "policies") for name in stamp)


def test_a_run_stops_before_the_next_step_when_the_code_changed_and_resume_goes_on(tmp_path):
    stamps = iter([{"controller/a.py": (1, 1)},                             # at the start
                   {"controller/a.py": (1, 1)},                             # before step one
                   {"controller/a.py": (2, 5), "controller/new.py": (1, 1)}])   # before step two
    ran = []

    def step(name):
        return Step(name, "work", 1.0, lambda: ran.append(name) or {"name": name})

    path = tmp_path / "steps.json"
    log = StepLog(path, verb="learn", schema="graspcell.learn/1", identity={"rounds": 2},
                  echo=lambda line: None, sources=lambda: next(stamps))
    log.load(False)
    with pytest.raises(RunFailure) as caught:
        log.run([step("one"), step("two")], {"work": 1.0})
    message = str(caught.value)
    assert "\n" not in message
    assert "controller/a.py, controller/new.py" in message and "before step two" in message
    assert "--resume" in message
    assert ran == ["one"]
    assert list(json.loads(path.read_text())["steps"]) == ["one"]

    resumed = StepLog(path, verb="learn", schema="graspcell.learn/1", identity={"rounds": 2},
                      echo=lambda line: None, sources=lambda: {"controller/a.py": (2, 5)})
    resumed.load(True)
    done = resumed.run([step("one"), step("two")], {"work": 1.0})
    assert ran == ["one", "two"]
    assert list(done) == ["one", "two"]
