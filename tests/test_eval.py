"""`graspcell eval single` and `eval clutter` on scripted cells: aggregation, shortfalls, files, CLI."""

from __future__ import annotations

import json
from typing import Literal

import pytest

from adapters.base import World
from adapters.scripted import ScriptedWorld, ScriptedWorldConfig, parse_entry
from controller.config import registry
from controller.cli.main import main
from adapters.core.errors import BadInput, ConfigError
from controller.jobs.eval import eval_clutter, eval_single
from controller.jobs.eval_report import level_of
from tests.conftest import scripted_config


class ProbeWorldConfig(ScriptedWorldConfig):
    type: Literal["probe"] = "probe"
    can_name: bool = True


class ProbeWorld(ScriptedWorld):
    """A scripted world whose script depends on the one object it holds: `<set>:object<k>` succeeds
    on the first k-1 attempts of every 4 and fails (empty) on the others; so object1 never succeeds."""

    def __init__(self, cfg, context):
        super().__init__(cfg, context)
        objects = context.objects
        if ":object" in objects:
            k = int(objects.rpartition("object")[2])
            self._entries = [parse_entry("success" if i < k - 1 else "empty") for i in range(4)]


class UnnamedWorld(World):
    """A world that is not `NamedObjects` (capability by type): eval single must refuse it before
    anything runs, so its motions are never called."""

    def __init__(self, cfg, context):
        self.cfg = cfg


for _name in UnnamedWorld.__abstractmethods__:
    setattr(UnnamedWorld, _name, lambda self, *a: pytest.fail("the unnamed world was driven"))
UnnamedWorld.__abstractmethods__ = frozenset()


def make_probe(cfg, context) -> World:
    return (ProbeWorld if cfg.can_name else UnnamedWorld)(cfg, context)


if "probe" not in registry.worlds.names():
    registry.worlds.register("probe", config="tests.test_eval:ProbeWorldConfig", factory="tests.test_eval:make_probe")


def probe_config(**sections):
    return scripted_config(**{"world": {"type": "probe"}, "gripper": {"type": "omni4"},
                              "policy": {"type": "random"}, **sections})


def quiet(_text: str) -> None:
    pass


def test_levels_follow_the_paper():
    assert level_of("ycb_l1:tennis_ball") == "Level-1"
    assert level_of("ycb_l2:banana") == "Level-2"
    assert level_of("toys:object3") == "toys"


def test_the_scripted_world_names_the_objects_of_a_set():
    cfg = probe_config()
    world = ProbeWorld(cfg.world, cfg.context)
    names = world.set_members("ycb_l1+ycb_l2")
    assert len(names) == 16 and names[0] == "ycb_l1:object1" and names[-1] == "ycb_l2:object8"
    assert world.set_members("toys+ycb_l2:object3") == [f"toys:object{k}" for k in range(1, 26)] + ["ycb_l2:object3"]


OBJECTS = "ycb_l1:object1+ycb_l1:object4+ycb_l2:object2+ycb_l2:object6"


def test_single_runs_each_object_alone_and_aggregates_per_object_level_and_seed(tmp_path):
    cfg = probe_config(task={"objects": OBJECTS, "attempts": 4})
    doc = eval_single(cfg, out=tmp_path, seeds=[0, 7], print_table=quiet)

    assert doc["schema"] == "graspcell.results/1"
    assert doc["protocol"]["object_names"] == OBJECTS.split("+")
    assert [(r["seed"], r["object"]) for r in doc["runs"]][:5] == [
        (0, "ycb_l1:object1"), (0, "ycb_l1:object4"), (0, "ycb_l2:object2"), (0, "ycb_l2:object6"), (7, "ycb_l1:object1")]
    assert all(r["attempted"] == 4 and r["not_attempted"] == 0 for r in doc["runs"])
    # object k succeeds min(k-1, 4) of every 4 attempts, on both seeds
    per_object = doc["per_object"]
    assert {name: (b["successes"], b["attempts"]) for name, b in per_object.items()} == {
        "ycb_l1:object1": (0, 8), "ycb_l1:object4": (6, 8), "ycb_l2:object2": (2, 8), "ycb_l2:object6": (8, 8)}
    assert per_object["ycb_l2:object6"]["level"] == "Level-2"
    l1, l2 = doc["per_level"]["Level-1"], doc["per_level"]["Level-2"]
    assert (l1["successes"], l1["attempts"], l2["successes"], l2["attempts"]) == (6, 16, 10, 16)
    lo, hi = l1["success_rate_ci95"]
    assert lo < l1["success_rate"] == 6 / 16 < hi
    assert {seed: b["successes"] for seed, b in doc["per_seed"].items()} == {"0": 8, "7": 8}
    assert doc["totals"]["attempts"] == 32 == len(doc["attempts"])
    assert doc["totals"]["outcomes"] == {"success": 16, "empty": 16}

    record = doc["attempts"][0]
    assert {"object", "level", "seed", "outcome", "t_c_s", "t_e_s", "grasp", "truth"} <= set(record)
    assert record["objects"] == record["object"] == "ycb_l1:object1"
    # the protocol, in the resolved config saved with the results
    assert doc["config"]["task"]["place"] == "back" and doc["config"]["task"]["num_objects"] == 1
    assert (doc["config"]["task"]["trials"], doc["config"]["task"]["attempts"]) == (4, 1)   # a scene per attempt
    assert doc["runs"][0]["scene_seeds"] == [0, 1, 2, 3] and doc["runs"][4]["scene_seeds"] == [7, 8, 9, 10]
    assert doc["protocol"]["between_attempts"] == "scene re-dropped"

    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["per_level"] == doc["per_level"]
    md = (tmp_path / "results.md").read_text()
    assert "| Level-1 |" in md and "| ycb_l2:object6 | Level-2 |" in md
    assert (tmp_path / "per_object.png").read_bytes()[:4] == b"\x89PNG"


def test_single_counts_attempts_never_made_as_failures(tmp_path):
    cfg = probe_config(task={"objects": "ycb_l1:object5", "attempts": 6},
                       policy={"type": "scripted", "script": ["grasp", "grasp", "none"], "fixed": False})
    doc = eval_single(cfg, out=tmp_path, print_table=quiet)
    run, = doc["runs"]
    # each attempt is its own scene: the policy's third plan of every three finds nothing there
    assert run["reasons"] == {"budget_spent": 4, "no_grasp": 2}
    assert run["attempted"] == 4 and run["not_attempted"] == 2
    block = doc["per_object"]["ycb_l1:object5"]
    assert (block["successes"], block["attempts"], block["attempted"]) == (4, 6, 4)
    assert block["success_rate"] == pytest.approx(4 / 6)
    assert block["outcomes"] == {"success": 4, "not_attempted": 2}
    assert doc["totals"]["not_attempted"] == 2


def test_single_is_replayable_from_its_seeds(tmp_path):
    cfg = probe_config(task={"objects": "ycb_l2:object2+ycb_l2:object3", "attempts": 3})
    a = eval_single(cfg, out=tmp_path / "a", seeds=[3], print_table=quiet)
    b = eval_single(cfg, out=tmp_path / "b", seeds=[3], print_table=quiet)
    def grasps(doc):
        return [(r["object"], r["grasp"]["u_px"], r["grasp"]["angle_rad"], r["outcome"]) for r in doc["attempts"]]

    assert grasps(a) == grasps(b)
    c = eval_single(cfg, out=tmp_path / "c", seeds=[4], print_table=quiet)
    assert grasps(a) != grasps(c)


def test_single_needs_a_world_that_can_name_its_objects(tmp_path):
    with pytest.raises(ConfigError, match=r"^world.type: 'probe' cannot put one named object"):
        eval_single(probe_config(world={"type": "probe", "can_name": False}), out=tmp_path, print_table=quiet)
    with pytest.raises(ConfigError, match=r"^task.objects: 'kitchen': the scripted world knows the sets"):
        eval_single(probe_config(task={"objects": "kitchen"}), out=tmp_path, print_table=quiet)


def test_seeds_are_checked(tmp_path):
    with pytest.raises(BadInput, match="repeated"):
        eval_single(probe_config(), out=tmp_path, seeds=[1, 1], print_table=quiet)
    with pytest.raises(BadInput, match=">= 0"):
        eval_clutter(probe_config(), out=tmp_path, seeds=[-2], print_table=quiet)


def test_clutter_reports_success_and_declutter_per_trial_and_in_total(tmp_path):
    cfg = scripted_config(world={"type": "scripted", "script": ["success", "empty", "empty", "success"]},
                          gripper={"type": "rg6"}, policy={"type": "random"},
                          task={"objects": "ycb_l1+ycb_l2", "num_objects": 3, "attempts": 8, "trials": 2})
    doc = eval_clutter(cfg, out=tmp_path, seeds=[0, 50], print_table=quiet)
    # the paper's protocol: two failures in a row do not end the trial, only a clear bin or the budget
    assert doc["config"]["cycle"]["consecutive_failures_limit"] == 8
    trials = doc["trials"]
    assert [(t["seed"], t["trial"], t["scene_seed"]) for t in trials] == [(0, 1, 0), (0, 2, 1), (50, 1, 50), (50, 2, 51)]
    for t in trials:
        assert t["objects_placed"] == 3
        assert t["objects_removed"] == t["successes"]
        assert t["reason"] in ("bin_clear", "budget_spent")
    total = doc["totals"]
    assert total["objects_placed"] == 12
    assert total["objects_removed"] == sum(t["objects_removed"] for t in trials)
    assert total["declutter_rate"] == pytest.approx(total["objects_removed"] / 12)
    assert total["attempts"] == len(doc["attempts"]) == sum(t["attempts"] for t in trials)
    assert set(doc["per_seed"]) == {"0", "50"}
    assert "declutter rate" in (tmp_path / "results.md").read_text()
    assert (tmp_path / "per_trial.png").exists()


def test_clutter_keeps_an_explicit_failure_limit(tmp_path):
    from controller.config.compose import build_config

    raw = {"world": {"type": "scripted", "script": ["empty"]}, "gripper": {"type": "omni2"},
           "policy": {"type": "random"}, "bus": {"enabled": False}, "task": {"attempts": 10},
           "cycle": {"consecutive_failures_limit": 3}}
    cfg = build_config(raw, "<test>", {"cycle.consecutive_failures_limit": "cycle.consecutive_failures_limit=3"})
    doc = eval_clutter(cfg, out=tmp_path, print_table=quiet)
    assert doc["trials"][0]["reason"] == "consecutive_failures" and doc["trials"][0]["attempts"] == 3


def write_config(tmp_path, body: str):
    path = tmp_path / "cell.toml"
    path.write_text(body)
    return str(path)


CELL = """
[world]
type = "probe"
[gripper]
type = "omni4"
[policy]
type = "random"
[bus]
enabled = false
"""


def test_cli_eval_single_uses_the_paper_count_unless_told(tmp_path, capsys):
    cfg = write_config(tmp_path, CELL)
    assert main(["eval", "single", "--config", cfg, "--objects", "ycb_l1:object3", "--out", str(tmp_path / "a"),
                 "--log-level", "error"]) == 0
    doc = json.loads((tmp_path / "a" / "results.json").read_text())
    assert doc["protocol"]["attempts_per_object"] == 10
    assert doc["per_object"]["ycb_l1:object3"]["attempts"] == 10
    assert "ycb_l1:object3" in capsys.readouterr().out
    assert main(["eval", "single", "--config", cfg, "--objects", "ycb_l1:object3", "--set", "task.attempts=3",
                 "--out", str(tmp_path / "b"), "--log-level", "error"]) == 0
    assert json.loads((tmp_path / "b" / "results.json").read_text())["totals"]["attempts"] == 3
    assert main(["eval", "single", "--config", cfg, "--objects", "ycb_l1:object3", "--attempts-per-object", "2",
                 "--set", "task.attempts=3", "--out", str(tmp_path / "c"), "--log-level", "error"]) == 0
    assert json.loads((tmp_path / "c" / "results.json").read_text())["totals"]["attempts"] == 2


def test_cli_eval_clutter(tmp_path):
    cfg = write_config(tmp_path, CELL)
    assert main(["eval", "clutter", "--config", cfg, "--trials", "2", "--attempts", "3", "--seeds", "4", "9",
                 "--set", "task.num_objects=2", "--out", str(tmp_path), "--log-level", "error"]) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["protocol"] == {"kind": "clutter", "objects": "ycb_l1+ycb_l2", "num_objects": 2, "trials": 2,
                               "attempts": 3, "seeds": [4, 9]}
    assert len(doc["trials"]) == 4


@pytest.mark.parametrize("argv, message", [
    (["eval", "single", "--attempts-per-object", "0"], "--attempts-per-object 0: must be at least 1"),
    (["eval", "clutter", "--trials", "-1"], "--trials -1: must be at least 1"),
    (["eval", "single", "--seeds", "1", "1"], "a seed is repeated"),
    (["eval", "single", "--objects", "kitchen"], "task.objects: 'kitchen'"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, message):
    cfg = write_config(tmp_path, CELL)
    assert main([*argv, "--config", cfg, "--out", str(tmp_path / "out"), "--log-level", "error"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_cli_eval_needs_a_kind_and_an_out_dir(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["eval", "single"])
    assert exc.value.code == 2
    assert "--out" in capsys.readouterr().err


def test_clutter_table_shows_the_pushes_and_the_trials_ending_bin_clear(tmp_path, monkeypatch):
    import controller.cycle.cell as cell_module
    from tests.test_cycle_push import CentrePush

    # the scripted world has no depth for GeometricPush: a rule that pushes wherever it is asked
    monkeypatch.setattr(cell_module, "build_push_rule", lambda cfg, world: CentrePush())
    cfg = scripted_config(world={"type": "scripted", "script": ["success"], "push_script": ["moved", "no_move"]},
                          gripper={"type": "omni4"}, policy={"type": "scripted", "script": ["none", "grasp"], "push": True},
                          task={"objects": "ycb_l1", "num_objects": 2, "attempts": 5, "trials": 2})
    doc = eval_clutter(cfg, out=tmp_path, print_table=quiet)
    total = doc["totals"]
    assert total["pushes"] == 4 and total["push_outcomes"] == {"moved": 2, "no_move": 2}
    assert total["attempts"] == 4 and total["trials_bin_clear"] == 2 and total["bin_clear_rate"] == 1.0
    md = (tmp_path / "results.md").read_text()
    assert "| seed | trial | successes | success rate | declutter | pushes | end |" in md
    assert "| 0 | 1 | 2/2 |" in md and "| 2/2 | 2 | bin_clear |" in md
    assert "| pushes | 4 (moved 2, no_move 2) |" in md
    assert "| trials ending bin_clear | 2/2 |" in md
