"""Issue 26's findings on `run --out`, the config and exit codes: one run per --out (a lock, the second
refused at start), no writing through a symlink, a full disk told in one line with whole lines kept,
non-finite and out-of-range numbers and bad object sets refused by `config validate` as by `run`,
`pin_cpu` checked before any thread starts and `auto` spread over the host's CPUs, and the exit codes
of faulted trials and of an early SIGTERM."""

from __future__ import annotations

import fcntl
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_cli import SCRIPTED, graspcell

ROOT = Path(__file__).resolve().parent.parent
RUN = ["run", "--config", "config/scripted.toml"]


def last_line(stderr: str) -> str:
    assert "Traceback" not in stderr and "Exception in thread" not in stderr, stderr
    return stderr.strip().splitlines()[-1]


def whole_lines(path: Path) -> list[dict]:
    text = path.read_bytes()
    assert text == b"" or text.endswith(b"\n"), "the file ends with a whole line"
    return [json.loads(line) for line in text.splitlines()]


# ---------------------------------------------------------------- 4. one run per --out


def test_a_second_run_into_a_live_runs_out_is_refused_and_the_first_keeps_its_results(tmp_path):
    out = tmp_path / "out"
    first = subprocess.Popen([sys.executable, "-m", "controller.cli", *RUN, "--forever", "--out", str(out)],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while not ((out / "attempts.jsonl").exists() and (out / "attempts.jsonl").stat().st_size > 2000):
            assert time.monotonic() < deadline, "the first run wrote no attempts"
            time.sleep(0.05)
        second = graspcell(*RUN, "--forever", "--out", str(out))
        assert second.returncode == 2
        assert "another graspcell run is writing into it (pid" in last_line(second.stderr)
    finally:
        first.send_signal(signal.SIGTERM)
        assert first.wait(30) == 0
    doc = json.loads((out / "results.json").read_text())
    assert doc["totals"]["attempts"] == len(doc["attempts"]) == len(whole_lines(out / "attempts.jsonl"))


def test_run_refuses_an_out_whose_lock_is_held(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        r = graspcell(*RUN, "--trials", "1", "--out", str(out))
    finally:
        os.close(fd)
    assert r.returncode == 2 and "one run per --out" in last_line(r.stderr)
    assert sorted(p.name for p in out.iterdir()) == [".lock"]   # nothing renamed, nothing written


# ---------------------------------------------------------------- 6. symlinks


@pytest.mark.parametrize("name", ["attempts.jsonl", "trials.jsonl", "results.md"])
def test_a_symlink_in_out_is_refused_and_its_target_untouched(tmp_path, name):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "precious.txt"
    target.write_text("precious\n")
    (out / name).symlink_to(target)
    (out / "results.json").write_text("{}")   # newer than the target: a finished run's files, as it looks
    r = graspcell(*RUN, "--trials", "1", "--out", str(out))
    assert r.returncode == 2 and f"{name}: is a symlink" in last_line(r.stderr)
    assert target.read_text() == "precious\n"


# ---------------------------------------------------------------- 5. a full disk


def _small_disk():   # a fake full disk: the child may not grow a file past 20 kB (EFBIG, not a signal)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))


def test_a_full_disk_stops_the_run_in_one_line_and_keeps_whole_lines(tmp_path):
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "controller.cli", *RUN, "--forever", "--out", str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60, preexec_fn=_small_disk)
    assert r.returncode == 1
    line = last_line(r.stderr)
    assert "attempts.jsonl: cannot write attempt" in line and "the run stops" in line, line
    kept = whole_lines(out / "attempts.jsonl")
    assert kept and f"the {len(kept)} attempts before it are kept" in line
    assert [a["attempt"] for a in kept] == list(range(1, len(kept) + 1))


# ---------------------------------------------------------------- 10, 11, 12: config validate = run


@pytest.mark.parametrize(("override", "needle"), [
    ("cycle.timeouts.observe=inf", "finite number"),
    ("cycle.timeouts.observe=nan", "finite number"),
    ("cycle.timeouts.observe=1e300", "less than or equal to 86400"),
    ("cycle.failure_memory_px=inf", "finite number"),
    ("cycle.pin_cpu=-1", "not one this process may run on"),
    ("cycle.pin_cpu=99", "not one this process may run on"),
    ("task.objects=ycb_l9", "unknown set 'ycb_l9'"),
    ("task.objects=/etc", "'/etc' holds no *.urdf files"),
    ("task.objects=ycb_l1:nosuch", "has no object 'nosuch'"),
    ("cell.seed=1180591620717411303424", "less than or equal to"),
])
def test_config_validate_refuses_what_run_refuses(override, needle, capsys):
    from controller.cli.main import main

    assert main(["config", "validate", "--set", override]) == 2
    assert needle in last_line(capsys.readouterr().err)


def test_run_with_a_cpu_it_cannot_have_is_one_line_no_thread_traceback(tmp_path):
    r = graspcell(*RUN, "--set", "cycle.pin_cpu=-1", "--trials", "1", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "cycle.pin_cpu" in last_line(r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_timeout_of_1e300_never_reaches_the_cycle(tmp_path):
    r = graspcell(*RUN, "--set", "cycle.timeouts.observe=1e300", "--trials", "1")
    assert r.returncode == 2 and "cycle.timeouts.observe" in last_line(r.stderr)


# ---------------------------------------------------------------- 21. pin_cpu = "auto"


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs two CPUs")
def test_auto_pin_takes_a_cpu_no_other_live_cell_has_claimed(tmp_path):
    allowed = sorted(os.sched_getaffinity(0))
    env = dict(os.environ, GRASPCELL_CPU_CLAIMS=str(tmp_path))
    ask = [sys.executable, "-c", "import os; from controller.cycle.bounded import auto_cpu; "
           "print(auto_cpu(os.sched_getaffinity(0)))"]
    assert subprocess.run(ask, env=env, capture_output=True, text=True, cwd=ROOT).stdout.strip() == str(allowed[0])
    fd = os.open(tmp_path / f"{allowed[0]}.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)   # a live cell holds the first CPU
    try:
        got = subprocess.run(ask, env=env, capture_output=True, text=True, cwd=ROOT).stdout.strip()
    finally:
        os.close(fd)
    assert got == str(allowed[1])


# ---------------------------------------------------------------- 17. exit codes


def test_faults_in_every_attempt_end_the_trial_on_faults_and_exit_1(tmp_path):
    out = tmp_path / "out"
    r = graspcell(*RUN, "--set", 'world.script=["error:close"]', "--trials", "1",
                  "--out", str(out), "--log-level", "error")   # the code's default limits: 2 failures, 3 faults
    assert r.returncode == 1 and "ended on faults" in last_line(r.stderr)
    assert [t["reason"] for t in json.loads((out / "results.json").read_text())["trials"]] == ["faults"]


def test_eval_clutter_with_a_trial_ended_on_faults_exits_1_with_its_results(tmp_path):
    out = tmp_path / "ev"
    r = graspcell("eval", "clutter", *SCRIPTED, "--set", 'world.script=["error:close"]', "--trials", "1",
                  "--attempts", "5", "--out", str(out), "--log-level", "error")
    assert r.returncode == 1 and "seed 0, trial 1 ended on faults" in last_line(r.stderr)
    assert json.loads((out / "results.json").read_text())["trials"][0]["reason"] == "faults"


def _caught(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return int(line.split()[1], 16)
    return 0


def _wait_caught(pid: int, timeout_s: float = 20.0) -> str:
    deadline, interpreter_up = time.monotonic() + timeout_s, None
    while time.monotonic() < deadline:
        mask = _caught(pid)
        if mask & (1 << (signal.SIGTERM - 1)):
            return "run"
        if mask & (1 << (signal.SIGINT - 1)) and interpreter_up is None:
            interpreter_up = time.monotonic()
        if interpreter_up is not None and time.monotonic() - interpreter_up > 0.3:
            return "timer"
        time.sleep(0.002)
    raise AssertionError("the interpreter never started")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc/PID/status")
def test_sigterm_while_the_run_starts_still_writes_the_results_and_exits_0(tmp_path):
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "controller.cli", *RUN, "--forever", "--out", str(out)],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # the signal goes once the run catches SIGTERM, or 0.3 s after the interpreter set up its own SIGINT
    # handler, whichever comes first: before the fix the run caught it only after its imports (most
    # of a second), so this SIGTERM killed it (143) with nothing written
    _wait_caught(p.pid)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert json.loads((out / "results.json").read_text())["schema"] == "graspcell.results/1"


@pytest.mark.parametrize("where", ["/dev/zero", "fifo", "dir"])
def test_a_config_that_is_not_a_regular_file_is_refused_at_once(tmp_path, where):
    path = {"/dev/zero": Path("/dev/zero"), "fifo": tmp_path / "c.toml", "dir": tmp_path}[where]
    if where == "fifo":
        os.mkfifo(path)
    # before the fix: /dev/zero read until memory ran out, a FIFO waited on (the timeout fails the test)
    r = graspcell("config", "validate", str(path), timeout=20)
    assert r.returncode == 2 and "not a regular file" in last_line(r.stderr)


def test_read_regular_refuses_what_is_not_a_regular_file_of_bounded_size(tmp_path):
    from adapters.core.errors import ConfigError
    from adapters.core.files import read_regular

    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "big").write_bytes(b"x" * 2000)
    for path, needle in ((tmp_path / "fifo", "not a regular file"), ("/dev/zero", "not a regular file"),
                         (tmp_path, "not a regular file"), (tmp_path / "big", "larger than")):
        with pytest.raises(ConfigError, match=needle):
            read_regular(path, 1000, ConfigError)
    assert read_regular(tmp_path / "big", 2000, ConfigError) == b"x" * 2000


def test_reproduce_resume_with_a_fifo_for_its_steps_file_is_one_line(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    os.mkfifo(out / "steps.json")
    r = graspcell("reproduce", "--out", str(out), "--resume", timeout=30)   # before the fix: waited on the FIFO
    assert r.returncode == 2 and "not a regular file" in last_line(r.stderr)


@pytest.mark.parametrize("call", [
    "from adapters.real.calibration import load_calibration as f; f('/dev/zero')",
    "from pathlib import Path; from adapters.real.calibration_data import _read, SAMPLES_FORMAT as F; "
    "_read(Path('/dev/zero'), F)",
], ids=["calibration", "handeye-samples"])
def test_a_calibration_file_that_is_dev_zero_is_refused_not_read_forever(call):
    # before the fix /dev/zero was read until memory ran out: the child's address space is capped at 2 GiB
    code = ("import resource; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
            "from adapters.core.errors import ConfigError\n"
            f"try:\n    {call}\nexcept ConfigError as e:\n    print('refused:', e)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert "refused: /dev/zero: not a regular file" in r.stdout, r.stdout + r.stderr[-500:]
