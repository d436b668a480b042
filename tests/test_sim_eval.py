"""`eval single` on the pybullet cell: one named object alone in the bin."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from adapters.core.errors import ConfigError

pytestmark = pytest.mark.sim


def test_a_set_names_its_objects_and_one_can_be_picked_alone():
    from adapters.pybullet.objects import resolve_set, set_members

    members = set_members("ycb_l1+ycb_l2")
    assert len(members) == 16 and "ycb_l1:mug" in members and "ycb_l2:banana" in members
    assert [s.name for s in resolve_set("ycb_l1:mug")] == ["mug"]
    with pytest.raises(ConfigError, match="'ycb_l1' has no object 'teapot'; it has: .*mug"):
        resolve_set("ycb_l1:teapot")


def test_eval_single_on_the_pybullet_cell(tmp_path):
    out = tmp_path / "ev"
    r = subprocess.run([sys.executable, "-m", "controller.cli", "eval", "single", "--objects", "ycb_l1:mug+ycb_l2:banana",
                        "--attempts-per-object", "1", "--set", "bus.enabled=false", "--out", str(out)],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads((out / "results.json").read_text())
    assert doc["config"]["world"]["type"] == "pybullet"
    assert set(doc["per_object"]) == {"ycb_l1:mug", "ycb_l2:banana"}
    assert len(doc["attempts"]) == 2
