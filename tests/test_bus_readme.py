"""The README's "Subscribing from your own code" snippet, run as written (only the endpoint is this
test's port) in a fresh interpreter that imports no graspcell module, against a running scripted cell."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.bus_support import CellThread, endpoint, free_port, bus_logging  # noqa: F401 (autouse)
from tests.test_bus_live import live_config

pytestmark = pytest.mark.zenoh

README = Path(__file__).resolve().parent.parent / "README.md"


def snippet() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Subscribing from your own code", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_snippet_imports_nothing_of_graspcell():
    code = snippet()
    assert "import zenoh" in code
    assert not re.search(r"^\s*(from|import)\s+(controller|adapters|policies|graspcell)\b", code, re.M)


def test_the_readme_subscriber_sees_a_trial_from_plain_zenoh():
    port = free_port()
    code = snippet().replace("tcp/127.0.0.1:7447", endpoint(port))
    # a proof that the subscriber's interpreter never loads graspcell code
    code += "\nimport sys\nassert not {'controller', 'adapters', 'policies'} & set(sys.modules)\n"
    world = {"type": "scripted", "script": ["success"], "real_time": True,
             "approach_s": 0.1, "close_s": 0.05, "lift_s": 0.1, "place_s": 0.05, "home_s": 0.05}
    # forever: however late the snippet's interpreter starts, a trial still ends while it listens
    cell = CellThread(live_config("readme", port, world=world, task={"num_objects": 4, "attempts": 20}),
                      forever=True)
    cell.start(listening_on=port)
    try:
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                              cwd="/")   # not the repository: graspcell cannot be imported by accident
    finally:
        cell.abandon()
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    # the trial's end, then maybe the next trial's first messages before the session closed
    ended = [i for i, line in enumerate(lines) if " ended: " in line]
    assert len(ended) == 1 and re.fullmatch(r"readme trial \d+ ended: bin_clear 4 of 4", lines[ended[0]]), lines
    moves = [line.split() for line in lines[:ended[0]]]
    assert moves and all(m[0] == "readme" and m[3] == "->" and m[-1] == "omni4" for m in moves)
    assert moves[-1][4] == "done"
    # every live transition arrived: after the cached message (when there was one yet), no gap
    seqs = [int(m[1]) for m in moves]
    assert _contiguous(seqs[1:]) or _contiguous(seqs), seqs


def _contiguous(seqs: list[int]) -> bool:
    return bool(seqs) and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
