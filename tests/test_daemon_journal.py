"""`graspcell run` as a daemon (issue 13 item 2): every finished attempt is appended to
DIR/attempts.jsonl as it happens (each trial's summary to trials.jsonl), so `kill -9` keeps them;
results.json is built from those files; the scoreboard keeps only tallies; a second SIGTERM right after the first still writes the results."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from controller.jobs.run import run_job
from tests.conftest import scripted_config

ROOT = Path(__file__).resolve().parent.parent


def _daemon(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "controller.cli", "run", "--config", "config/scripted.toml",
                             "--forever", "--out", str(out)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _wait_for_lines(path: Path, n: int, timeout_s: float = 20.0, required: bool = True) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.read_bytes().count(b"\n") >= n:
            return
        time.sleep(0.02)
    if required:
        raise AssertionError(f"{path}: fewer than {n} lines after {timeout_s} s")


def _records(path: Path) -> list[dict]:
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    assert lines[-1] == "", "the last line is whole (ends in a newline)"
    return [json.loads(line) for line in lines[:-1]]


def _killed_daemon(out: Path, lines: int) -> int:
    """A forever run into `out`, SIGKILLed once its attempts.jsonl holds `lines` lines; its return code."""
    proc = _daemon(out)
    try:
        _wait_for_lines(out / "attempts.jsonl", lines)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    return proc.returncode


def test_kill_9_of_a_forever_run_keeps_every_finished_attempt(tmp_path):
    out = tmp_path / "run"
    assert _killed_daemon(out, 50) == -signal.SIGKILL
    records = _records(out / "attempts.jsonl")
    assert len(records) >= 50
    assert [r["attempt"] for r in records] == list(range(1, len(records) + 1))   # no gap, no repeat
    assert all({"attempt", "trial", "outcome", "success", "t_c_s", "t_e_s"} <= r.keys() for r in records)
    assert not (out / "results.json").exists()


def test_results_json_is_built_from_the_journal_and_matches_it(tmp_path):
    cfg = scripted_config(task={"trials": 3})
    totals = run_job(cfg, out=tmp_path, install_signals=False, print_table=lambda _t: None)
    doc = json.loads((tmp_path / "results.json").read_text())
    journal = _records(tmp_path / "attempts.jsonl")
    assert doc["attempts"] == journal
    assert len(journal) == totals["attempts"] == doc["totals"]["attempts"] > 0
    assert len(doc["trials"]) == 3 == doc["totals"]["trials"]
    assert doc["trials"] == _records(tmp_path / "trials.jsonl")
    assert [t["trial"] for t in doc["trials"]] == [1, 2, 3] and all(t["done"] for t in doc["trials"])


def test_run_job_keeps_no_attempt_records_nor_trial_summaries_in_memory(tmp_path, monkeypatch):
    from controller.cycle import scoreboard

    boards = []
    original = scoreboard.Scoreboard.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        boards.append(self)

    monkeypatch.setattr(scoreboard.Scoreboard, "__init__", spy)
    run_job(scripted_config(task={"trials": 2}), out=tmp_path, install_signals=False, print_table=lambda _t: None)
    assert boards and all(b.records == [] and b.summaries == [] for b in boards)   # only tallies
    assert boards[-1].attempts > 0


def _two_sigterms(out: Path, gap_s: float | None) -> int:
    proc = _daemon(out)
    try:
        _wait_for_lines(out / "attempts.jsonl", 20, timeout_s=60)   # running by then (a loaded host starts it slowly)
        proc.send_signal(signal.SIGTERM)
        if gap_s is not None:
            time.sleep(gap_s)
        proc.send_signal(signal.SIGTERM)
        return proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_two_sigterms_50_ms_apart_never_kill_the_run_before_its_results(tmp_path):
    """Before: exit -15 (143 from a shell), no results.json. A second signal that comes while the run
    is still going stops it at once (130); one that comes after the run has finished its stop (the
    scripted cell stops within milliseconds) finds the results written and the handlers still there."""
    out = tmp_path / "run"
    code = _two_sigterms(out, 0.05)
    assert code in (130, 0), code
    doc = json.loads((out / "results.json").read_text())
    assert doc["attempts"] == _records(out / "attempts.jsonl")
    assert doc["totals"]["attempts"] == len(doc["attempts"]) >= 20


def test_two_sigterms_back_to_back_write_the_results(tmp_path):
    """(Two signals sent back to back may reach the process as one: standard signals do not queue.)"""
    out = tmp_path / "run"
    code = _two_sigterms(out, None)
    assert code in (130, 0), code
    doc = json.loads((out / "results.json").read_text())
    assert doc["totals"]["attempts"] == len(doc["attempts"]) == len(_records(out / "attempts.jsonl"))


def test_a_second_signal_during_the_run_stops_it_at_once_after_writing_the_results(tmp_path):
    """In-process, deterministic: both SIGTERMs land inside the cycle (in a listener's hook)."""
    import pytest

    from controller.cycle.listener import CycleListener

    class Signaller(CycleListener):
        sent = 0

        def on_attempt(self, view, attempt):
            if attempt.number == 5:
                self.sent = 1
                os.kill(os.getpid(), signal.SIGTERM)   # stop: taken at the next safe point

        def on_transition(self, view, event, source, target):
            if self.sent == 1:                         # the next transition, inside the cycle
                self.sent = 2
                os.kill(os.getpid(), signal.SIGTERM)

    before = signal.getsignal(signal.SIGTERM)
    cfg = scripted_config(world={"script": ["empty"]}, task={"attempts": 1000})
    with pytest.raises(KeyboardInterrupt):
        run_job(cfg, forever=True, out=tmp_path, listeners=[Signaller()], print_table=lambda _t: None)
    assert signal.getsignal(signal.SIGTERM) is before   # put back
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["attempts"] == _records(tmp_path / "attempts.jsonl")
    assert 5 <= doc["totals"]["attempts"] == len(doc["attempts"])


def test_a_second_signal_while_an_attempt_is_handed_round_waits_until_every_listener_has_it(tmp_path):
    """Found by CI (totals 33, journal 32): the second SIGTERM landed after the scoreboard had counted
    an attempt and before the journal wrote it. Here both land inside that hand-off, in a listener
    that sits between the two; the journal still gets the attempt, then the run stops at once."""
    import pytest

    from controller.cycle.listener import CycleListener

    class SignalsMidHandOff(CycleListener):
        def on_attempt(self, view, attempt):
            if attempt.number == 5:
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGTERM)

    cfg = scripted_config(world={"script": ["empty"]}, task={"attempts": 1000})
    with pytest.raises(KeyboardInterrupt):
        run_job(cfg, forever=True, out=tmp_path, listeners=[SignalsMidHandOff()], print_table=lambda _t: None)
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["attempts"] == _records(tmp_path / "attempts.jsonl")
    assert doc["totals"]["attempts"] == len(doc["attempts"]) == 5


def test_signal_handlers_only_ask_and_a_second_signal_ends_a_long_adapter_call_within_a_poll():
    """The handlers raise nothing inside whatever the main thread is doing: the first queues `stop`,
    the second sets `abort`, which the runner's bounded wait sees within ABORT_POLL_S, even while
    an adapter call (here a 5 s one) is still running."""
    import time

    import pytest

    from adapters.core.errors import Aborted
    from controller.cycle.bounded import ABORT_POLL_S, BoundedCaller
    from controller.cycle.commands import CommandQueue
    from controller.cycle.signals import stop_on_signals

    commands = CommandQueue()
    guard = stop_on_signals(commands.stop, commands.abort)
    caller = BoundedCaller(abort=commands.abort_requested)
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        stops = _eventually(lambda: commands.drain())   # the guard's thread acts on the signal
        assert [r.kind for r in stops] == ["stop"] and not commands.abort_requested.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert _eventually(commands.abort_requested.is_set) and guard.interrupted
        start = time.monotonic()
        with pytest.raises(Aborted, match="sleep"):
            caller.call(10.0, time.sleep, 5.0, state="approach")
        assert time.monotonic() - start < ABORT_POLL_S + 0.5
    finally:
        guard()
        caller.close()


def test_a_run_started_into_the_dir_of_a_killed_one_keeps_the_killed_runs_files(tmp_path):
    """Before: the new run opened attempts.jsonl with "w", so a daemon restarted into its --out after a
    kill -9 (what a supervisor does) wiped every attempt the killed run had kept (found by
    benchmarks/hostile.py). A finished run's files are still replaced: its results.json holds them."""
    out = tmp_path / "run"
    _killed_daemon(out, 20)
    killed = {name: (out / name).read_bytes() for name in ("attempts.jsonl", "trials.jsonl")}
    run_job(scripted_config(task={"trials": 1}), out=out, install_signals=False, print_table=lambda _t: None)
    assert (out / "attempts.cut-1.jsonl").read_bytes() == killed["attempts.jsonl"]
    assert (out / "trials.cut-1.jsonl").read_bytes() == killed["trials.jsonl"]
    doc = json.loads((out / "results.json").read_text())
    assert doc["attempts"] == _records(out / "attempts.jsonl")   # the new run's, and only those
    assert doc["totals"]["trials"] == 1 and doc["attempts"][0]["attempt"] == 1

    run_job(scripted_config(task={"trials": 1}), out=out, install_signals=False, print_table=lambda _t: None)
    assert sorted(p.name for p in out.glob("*.jsonl")) == ["attempts.cut-1.jsonl", "attempts.jsonl",
                                                          "trials.cut-1.jsonl", "trials.jsonl"]


def test_only_the_files_of_a_run_that_ended_without_results_are_kept(tmp_path):
    from controller.listeners.journal import keep_cut_short

    (tmp_path / "attempts.jsonl").write_text("")                       # killed before its first attempt,
    (tmp_path / "trials.jsonl").write_text('{"trial": 1, "done": true}\n')   # after a trial with none
    assert keep_cut_short(tmp_path) == 1
    assert (tmp_path / "trials.cut-1.jsonl").read_text() == '{"trial": 1, "done": true}\n'
    assert (tmp_path / "attempts.cut-1.jsonl").read_text() == ""
    assert not (tmp_path / "attempts.jsonl").exists()

    (tmp_path / "attempts.jsonl").write_text('{"attempt": 1}\n')
    (tmp_path / "results.json").write_text("{}\n")                       # written after: a finished run
    os.utime(tmp_path / "results.json", ns=(time.time_ns() + 10**9,) * 2)
    assert keep_cut_short(tmp_path) is None
    assert (tmp_path / "attempts.jsonl").exists() and not (tmp_path / "attempts.cut-2.jsonl").exists()

    assert keep_cut_short(tmp_path / "nothing-here") is None


def test_the_reader_of_attempts_jsonl_leaves_out_a_torn_last_line(tmp_path):
    from controller.listeners.results import iter_journal

    path = tmp_path / "attempts.jsonl"
    path.write_bytes(b'{"attempt": 1}\n{"attempt": 2}\n{"attempt": 3, "trial"')   # a write cut by a kill
    assert list(iter_journal(path)) == [{"attempt": 1}, {"attempt": 2}]


def test_two_signals_during_a_hung_adapter_call_end_the_run_within_a_poll_with_its_results(tmp_path):
    """The second signal lands while approach hangs (60 s): the runner's bounded wait sees `abort`
    within ABORT_POLL_S, the session closes, results.json holds the attempts that finished."""
    import threading
    import time

    import pytest

    cfg = scripted_config(world={"script": ["success", "success", "timeout"], "hang_s": 60.0},
                          cycle={"timeouts": {"approach": 30.0}}, task={"attempts": 10})

    def two_signals():
        time.sleep(1.0)    # the third attempt's approach is hanging by then
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=two_signals, daemon=True).start()
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        run_job(cfg, out=tmp_path, print_table=lambda _t: None)
    assert time.monotonic() - start < 10    # not the 30 s bound, nor the 60 s hang
    doc = json.loads((tmp_path / "results.json").read_text())
    assert [a["outcome"] for a in doc["attempts"]] == ["success", "success"]
    assert doc["attempts"] == _records(tmp_path / "attempts.jsonl")


def _eventually(check, timeout_s: float = 2.0):
    """`check()` once it is truthy (or its last value after `timeout_s`)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = check()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(0.005)


_HOLDS_THE_LOG_LOCK = """
import os, signal, sys, threading
import structlog
from structlog._output import _get_lock_for_file
from controller.jobs.logs import configure
from controller.cycle.signals import stop_on_signals
configure("json", "info")
stopped = threading.Event()
guard = stop_on_signals(stopped.set)
with _get_lock_for_file(sys.stderr):     # the main thread is writing a log line when the signal comes
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(1000):                # bytecodes run: the handler runs here
        pass
print("stopped" if stopped.wait(5) else "not stopped", flush=True)
"""


def test_a_signal_that_comes_while_the_main_thread_writes_a_log_line_does_not_deadlock():
    """The handler used to log "stop requested" itself: when the signal came while the main thread held
    structlog's write lock (it logs every attempt), the handler waited for that lock forever (a daemon
    that SIGTERM left hanging, about once in 40 runs of two SIGTERMs 50 ms apart)."""
    proc = subprocess.run([sys.executable, "-c", _HOLDS_THE_LOG_LOCK], cwd=ROOT, capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 0 and proc.stdout.strip() == "stopped", (proc.returncode, proc.stdout, proc.stderr)
    assert "stop requested" in proc.stderr


def test_two_signals_while_the_process_starts_ask_for_a_stop_and_a_stop_at_once():
    from controller.cycle.commands import CommandQueue
    from controller.cycle.early import catch_early
    from controller.cycle.signals import stop_on_signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        catch_early()
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)
        commands = CommandQueue()
        guard = stop_on_signals(commands.stop, commands.abort)
        assert guard.interrupted and commands.abort_requested.is_set()
        assert [r.kind for r in commands.drain()][0] == "stop"
        guard()
    finally:
        for s, h in before.items():
            signal.signal(s, h)
