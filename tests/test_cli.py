"""The `graspcell` command as a user runs it: exit codes, one-line errors, the files it writes."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

SCRIPTED = ["--set", "world.type=scripted", "--set", "gripper.type=scripted", "--set", "policy.type=scripted",
            "--set", "bus.enabled=false"]   # the bus has its own tests; keep port 7447 free here


def graspcell(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "controller.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_run_scripted_writes_results(tmp_path):
    out = tmp_path / "dry"
    r = graspcell("run", *SCRIPTED, "--trials", "1", "--out", str(out), "--log-format", "json")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "results.json").read_text())
    assert doc["schema"] == "graspcell.results/1"
    assert doc["config"]["world"]["type"] == "scripted"
    totals = doc["totals"]
    assert totals["attempts"] == len(doc["attempts"]) > 0
    assert set(totals) >= {"success_rate", "success_rate_ci95", "mean_t_c_s", "mean_t_e_s", "mpph", "declutter_rate"}
    for record in doc["attempts"]:
        assert set(record) >= {"attempt", "trial", "grasp", "success", "outcome", "t_c_s", "t_e_s", "gripper",
                               "policy", "truth"}
        assert set(record["grasp"]) >= {"u_px", "v_px", "angle_rad", "x_m", "y_m", "score"}
    assert "success rate (95% Wilson)" in r.stdout and "MPPH" in r.stdout
    assert (out / "results.md").exists()
    # JSON log lines carry cell, trial and attempt
    lines = [json.loads(line) for line in r.stderr.splitlines() if line.startswith("{")]
    attempts = [line for line in lines if line["event"] == "attempt"]
    assert attempts and all({"cell", "trial", "attempt"} <= set(a) for a in attempts)


def test_unknown_key_is_one_line_exit_2(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[task]\nattempts = 3\ncolour = 'red'\n")
    r = graspcell("run", "--config", str(cfg))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert str(cfg) in r.stderr and "task.colour" in r.stderr


@pytest.mark.parametrize("args", [
    ["run", "--trials", "0"],
    ["run", "--set", "task.attempts"],
    ["run", "--set", "world.type=warp"],
    ["run", "--out", "/proc/graspcell-cannot-write-here"],
    ["config", "validate", "/nonexistent.toml"],
    ["diagram", "--out", "x.gif"],
    ["frobnicate"],
])
def test_bad_input_is_one_line_exit_2(args):
    r = graspcell(*args)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr


def test_config_show_prints_resolved_toml():
    r = graspcell("config", "show", "--set", "task.attempts=9")
    assert r.returncode == 0 and "[task]" in r.stdout and "attempts = 9" in r.stdout


def test_config_validate():
    r = graspcell("config", "validate")
    assert r.returncode == 0 and r.stdout.strip().endswith(": ok")


@pytest.mark.parametrize("suffix", [".mmd", ".dot"])
def test_diagram_text(tmp_path, suffix):
    out = tmp_path / f"cycle{suffix}"
    r = graspcell("diagram", "--out", str(out))
    assert r.returncode == 0
    text = out.read_text()
    for state in ("idle", "observe", "plan", "approach", "close", "lift", "verify", "place", "reset", "paused",
                  "fault", "done"):
        assert state in text


def test_diagram_svg_falls_back_to_mermaid_without_graphviz(tmp_path):
    import shutil

    out = tmp_path / "cycle.svg"
    r = graspcell("diagram", "--out", str(out))
    assert r.returncode == 0
    written = out if shutil.which("dot") else out.with_suffix(".mmd")
    assert written.exists() and r.stdout.strip() == str(written)
