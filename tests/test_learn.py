"""`graspcell learn` on the scripted cell: a 2-round miniature end to end, resumed after a kill
between and inside rounds without doing a finished step twice, and bad input refused in one line."""

from __future__ import annotations

import json
import os

import pytest

from controller.cli.main import main
from controller.jobs import learn as learn_mod
from controller.jobs.learn import LearnPlan, learn, one_sided_higher
from tests.conftest import scripted_config

SCRIPT = ["success", "empty", "dropped", "success", "collision"]
PLAN = dict(rounds=1, attempts_per_round=24, selection_seeds=(5,), selection_trials=1, epochs=1, patience=1,
            architecture="tiny", threads=1)


def cell():
    return scripted_config(world={"script": SCRIPT, "frame_px": 256}, task={"attempts": 4, "num_objects": 3},
                           collect={"shard_rows": 8})


@pytest.fixture(autouse=True)
def _one_thread(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "1")


def _steps(out):
    return json.loads((out / "steps.json").read_text())["steps"]


def test_a_two_round_miniature_collects_trains_evaluates_promotes_and_reports(tmp_path):
    report = learn(cell(), LearnPlan(**PLAN), tmp_path / "run", progress=False, echo=lambda _l: None)
    steps = _steps(tmp_path / "run")
    assert list(steps) == ["baseline-heuristic", "baseline-truth", "collect-r0", "train-r0", "eval-r0", "promote-r0",
                           "collect-r1", "train-r1", "eval-r1", "promote-r1"]
    assert "skipped" in steps["baseline-truth"]["result"]                 # the scripted world has no ground truth
    assert steps["collect-r0"]["result"]["guide"] is None                  # round 0: random grasps
    assert steps["collect-r1"]["result"]["guide"] == "round-0"             # then the best model guides
    assert steps["promote-r0"]["result"]["promoted"] is True
    assert steps["train-r1"]["result"]["data"] == [str(tmp_path / "run" / "data" / f"round-{k}") for k in (0, 1)]
    for k in (0, 1):
        assert steps[f"collect-r{k}"]["result"]["attempts"] == 24
        assert (tmp_path / "run" / "models" / f"round-{k}.safetensors").is_file()
    config = (tmp_path / "run" / "configs" / "collect-r1.toml").read_text()
    assert "explore_random = 0.2" in config and "top_k = 5" in config and "min_score = 0.0" in config
    results = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [r["round"] for r in results["rounds"]] == [0, 1] and results["best_round"] in (0, 1)
    assert "| 1 |" in report.read_text() and (tmp_path / "run" / "learning.png").is_file()


def test_a_killed_run_resumes_without_doing_a_finished_step_twice(tmp_path, monkeypatch):
    from controller.jobs import collect as collect_jobs
    from controller.jobs import train as train_jobs

    calls = {"collect": 0, "train": 0}
    real_collect, real_train = collect_jobs.collect_job, train_jobs.train_job

    def counting_collect(*a, **k):
        calls["collect"] += 1
        return real_collect(*a, **k)

    def killed_in_round_1(*a, **k):   # the kill lands inside round 1's training
        calls["train"] += 1
        if calls["train"] == 2:
            raise KeyboardInterrupt
        return real_train(*a, **k)

    monkeypatch.setattr(collect_jobs, "collect_job", counting_collect)
    monkeypatch.setattr(train_jobs, "train_job", killed_in_round_1)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        learn(cell(), LearnPlan(**PLAN), out, progress=False, echo=lambda _l: None)
    assert list(_steps(out)) == ["baseline-heuristic", "baseline-truth", "collect-r0", "train-r0", "eval-r0",
                                 "promote-r0", "collect-r1"]
    first = {name: s["seconds"] for name, s in _steps(out).items()}
    with pytest.raises(BadInputExit):    # resuming needs --resume
        _cli(out)
    learn(cell(), LearnPlan(**PLAN), out, resume=True, progress=False, echo=lambda _l: None)
    steps = _steps(out)
    assert len(steps) == 10 and calls == {"collect": 2, "train": 3}   # only train-r1 again, from its start
    assert all(steps[name]["seconds"] == seconds for name, seconds in first.items())   # kept, not redone


def test_a_finished_run_resumed_with_more_rounds_runs_only_the_new_rounds(tmp_path):
    out = tmp_path / "run"
    learn(cell(), LearnPlan(**PLAN), out, progress=False, echo=lambda _l: None)
    first = {name: s["seconds"] for name, s in _steps(out).items()}
    report = learn(cell(), LearnPlan(**{**PLAN, "rounds": 2}), out, resume=True, progress=False, echo=lambda _l: None)
    steps = _steps(out)
    assert list(steps)[len(first):] == ["collect-r2", "train-r2", "eval-r2", "promote-r2"]
    assert all(steps[name]["seconds"] == seconds for name, seconds in first.items())
    assert steps["train-r2"]["result"]["data"] == [str(out / "data" / f"round-{k}") for k in (0, 1, 2)]
    assert "| 2 |" in report.read_text()


class BadInputExit(Exception):
    pass


def _cli(out, *extra: str):
    code = main(["learn", "--config", "config/scripted.toml", "--rounds", "1", "--attempts-per-round", "24",
                 "--out", str(out), "--no-progress", *extra])
    if code == 2:
        raise BadInputExit
    return code


@pytest.mark.parametrize("args, says", [
    (["--rounds", "0", "--attempts-per-round", "5"], "--rounds 0: must be an integer >= 1"),
    (["--rounds", "1", "--attempts-per-round", "5", "--explore-random", "1.5"], "--explore-random 1.5"),
    (["--rounds", "1", "--attempts-per-round", "5", "--data", "/no/such/data"], "--data /no/such/data: no dataset"),
    (["--rounds", "1", "--attempts-per-round", "5", "--arch", "huge"], "--arch huge: allowed"),
    (["--rounds", "1", "--attempts-per-round", "5", "--selection-seeds", "3", "3"], "a seed is repeated"),
])
def test_bad_input_is_refused_in_one_line(tmp_path, capsys, args, says):
    code = main(["learn", "--config", "config/scripted.toml", *args, "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and says in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o" / "steps.json").exists()


def test_resuming_with_another_plan_is_refused(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "steps.json").write_text(json.dumps({"schema": "graspcell.learn/1", "plan": {"rounds": 7}, "steps": {}}))
    code = main(["learn", "--config", "config/scripted.toml", "--rounds", "1", "--attempts-per-round", "5",
                 "--out", str(out), "--resume", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "resume it with that plan" in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("k1, n1, k2, n2, higher", [
    (80, 100, 60, 100, True), (62, 100, 60, 100, False), (0, 0, 5, 10, False), (10, 10, 10, 10, False),
    (60, 100, 80, 100, False),
])
def test_the_promotion_rule(k1, n1, k2, n2, higher):
    assert one_sided_higher(k1, n1, k2, n2)[0] is higher


def test_learn_threads_default_to_the_free_cores():
    assert LearnPlan(rounds=1, attempts_per_round=1).threads == min(2, os.cpu_count() or 1)
    assert learn_mod.COST_S.keys() >= {"collect", "train", "eval", "promote"}


@pytest.mark.parametrize("extra, shown", [((), False), (("--log-level", "info"), True)])
def test_the_steps_info_lines_stay_out_of_the_progress_unless_asked(tmp_path, capsys, monkeypatch, extra, shown):
    import structlog

    def fake_learn(cfg, plan, out, **_kw):   # what an evaluation step logs for every attempt
        structlog.get_logger("graspcell.runner").info("attempt", outcome="success")

    monkeypatch.setattr(learn_mod, "learn", fake_learn)
    assert _cli(tmp_path / "o", *extra) == 0
    printed = capsys.readouterr()
    assert ("attempt" in printed.err) is shown, printed.err
