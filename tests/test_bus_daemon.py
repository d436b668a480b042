"""`graspcell run --forever` as a real process: SIGTERM/SIGINT finish at a safe point, publish the final
summary, drop the liveliness token and exit 0 within a bounded time."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from tests.bus_support import Collector, endpoint, free_port, plain_session, wait_listening, bus_logging  # noqa: F401 (autouse)

pytestmark = pytest.mark.zenoh

SCRIPTED = [
    "--set", "world.type=scripted", "--set", "gripper.type=scripted", "--set", "policy.type=scripted",
    "--set", "world.real_time=true", "--set", "world.approach_s=0.05", "--set", "world.close_s=0.02",
    "--set", "world.lift_s=0.05", "--set", "world.place_s=0.02", "--set", "world.home_s=0.02",
    "--set", "task.num_objects=3", "--set", "bus.hub_fallback=false", "--set", "bus.match_wait_s=0",
]


def start_daemon(cell: str, port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "controller.cli", "run", "--forever", "--log-format", "json",
           "--set", f"cell.id={cell}", "--set", f'bus.listen=["{endpoint(port)}"]', *SCRIPTED]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_listening(port, timeout_s=30)
    except AssertionError:
        proc.kill()
        raise
    return proc


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_daemon_cleanly_with_exit_0(signum):
    port = free_port()
    cell = f"daemon{int(signum)}"
    proc = start_daemon(cell, port)
    got = Collector()
    tokens = Collector()
    try:
        with plain_session(connect=[endpoint(port)]) as session:
            sub = session.declare_subscriber(f"graspcell/{cell}/status/**", got)
            live = session.liveliness().declare_subscriber(f"graspcell/{cell}/alive", tokens, history=True)
            assert tokens.wait_for(lambda c: (f"graspcell/{cell}/alive", "PUT") in c.raw)
            # --forever: a second trial starts after the first ends (3 objects)
            assert got.wait_for(lambda c: any(m.get("trial") == 2 for m in c.messages("/status/state")), 20)
            sent = time.monotonic()
            proc.send_signal(signum)
            out, err = proc.communicate(timeout=20)
            took = time.monotonic() - sent
            assert got.wait_for(lambda c: any(m["done"] for m in c.messages("/status/summary")
                                              if m["trial"] >= 2))
            assert tokens.wait_for(lambda c: (f"graspcell/{cell}/alive", "DELETE") in c.raw)
            live.undeclare()
            sub.undeclare()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err[-2000:]
    assert took < 10, took
    final = [m for m in got.messages("/status/summary") if m["done"]][-1]
    assert final["reason"] == "stopped"
    assert got.messages("/status/state")[-1]["state"] == "done"
    assert f"graspcell run — cell {cell}" in out and "Traceback" not in err
    assert '"stop requested"' in err
