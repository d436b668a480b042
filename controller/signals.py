"""SIGINT/SIGTERM for the jobs: the first asks for a stop, a second one stops at once.

    restore = stop_on_signals(lambda: commands.put("stop"))   # graspcell run / collect: the runner's queue
    restore = stop_on_signals(stop_requested.set)             # the fleet recorder: an event
    try:
        ...
    finally:
        if restore:
            restore()

The stop itself is the job's: a runner finishes the attempt in flight and ends at its next safe point.
A second signal raises KeyboardInterrupt (exit 130). Off the main thread nothing is installed (None).
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

import structlog

log = structlog.get_logger("graspcell.signals")

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def stop_on_signals(stop: Callable[[], None]) -> Callable[[], None] | None:
    """Install the handlers; returns the function that puts the old ones back (None off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    hits = {"n": 0}

    def handler(signum, _frame):
        hits["n"] += 1
        if hits["n"] > 1:
            raise KeyboardInterrupt
        log.info("stop requested", signal=signal.Signals(signum).name)
        stop()

    old = {s: signal.signal(s, handler) for s in SIGNALS}

    def restore() -> None:
        for s, h in old.items():
            signal.signal(s, h)

    return restore
