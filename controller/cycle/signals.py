"""SIGINT/SIGTERM for the jobs: the first asks for a stop, a second one for a stop at once.

    guard = stop_on_signals(commands.stop, commands.abort)   # a cell's session: the runner's queue
    guard = stop_on_signals(stop_requested.set)               # the fleet recorder: an event
    try:
        ...
    finally:
        if guard:
            guard()          # the old handlers back

The handlers only ask: `stop` and `abort` are requests the job takes at its own check points (the
runner: between adapter calls, and within a tenth of a second while it waits on one,
controller/cycle/bounded.py). A handler runs in the main thread between two of its bytecodes, so it
takes no lock: it counts and hands the signal to a small thread (a `SimpleQueue`, whose `put` is
safe in a handler), which logs and calls `stop` / `abort`. Logging or setting an `Event` from the
handler itself deadlocked the process about once in 40 runs: the main thread held structlog's
write lock (or the event's) when the signal came, and the handler waited for it forever. Nothing
is raised inside whatever the main thread was doing, so no signal can cut a listener's hand-off or
the writing of results in two. A job given no `abort` gets the old behaviour: the second signal
raises KeyboardInterrupt (exit 130). Off the main thread nothing is installed (None).
"""

from __future__ import annotations

import queue
import signal
import threading
from typing import Callable

import structlog

from controller.cycle.early import _count_early, _Early, catch_early  # noqa: F401  (catch_early: re-exported)

log = structlog.get_logger("graspcell.signals")

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class SignalGuard:
    """The installed handlers. Calling it puts the old ones back (idempotent); each signal only adds
    to the count, and `interrupted` says whether a second one came (a stop at once was asked for)."""

    def __init__(self, stop: Callable[[], None], abort: Callable[[], None] | None = None):
        self.stop = stop
        self.abort = abort
        self.hits = 0
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._worker = threading.Thread(target=self._take, name="signals", daemon=True)
        self._worker.start()
        self._old = {s: signal.signal(s, self._handler) for s in SIGNALS}
        early, _Early.hits = _Early.hits, 0
        if early:   # came while the process started (catch_early): a stop, and at once if more than one
            if any(h is _count_early for h in self._old.values()):
                self._old = {s: (signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL) for s in SIGNALS}
            log.info("stop requested while starting", signals=early)
            self.hits = early
            self.stop()
            if early > 1 and self.abort is not None:
                self.abort()
        elif any(h is _count_early for h in self._old.values()):
            self._old = {s: (signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL) for s in SIGNALS}

    @property
    def interrupted(self) -> bool:
        return self.hits > 1

    def _handler(self, signum, _frame) -> None:
        # no lock, no write, no Event here (the module's docstring): count, and hand it on
        self.hits += 1
        if self.hits == 2 and self.abort is None:
            raise KeyboardInterrupt
        if self.hits <= 2:
            self._inbox.put((self.hits, signum))
        # later ones: only counted

    def _take(self) -> None:
        """The signals' thread: what the handler may not do itself."""
        while True:
            item = self._inbox.get()
            if item is None:
                return
            hits, signum = item
            if hits == 1:
                log.info("stop requested", signal=signal.Signals(signum).name)
                self.stop()
            elif self.abort is not None:
                self.abort()

    def ignore_from_now(self) -> bool:
        """For a process about to exit: SIGINT/SIGTERM ignored from now on (the interpreter's
        finalization resets Python handlers to the default, which would kill it with 143 while it
        exits, but leaves an ignored signal ignored); returns `interrupted` as counted until then."""
        for s in SIGNALS:
            signal.signal(s, signal.SIG_IGN)
        self._old = {}
        return self.interrupted

    def __call__(self) -> None:
        old, self._old = self._old, {}
        for s, h in old.items():
            signal.signal(s, h)
        if old:
            self._inbox.put(None)   # after what the handler handed on: the thread acts on that, then ends


def stop_on_signals(stop: Callable[[], None], abort: Callable[[], None] | None = None) -> SignalGuard | None:
    """Install the handlers; returns the guard, which, called, puts the old ones back (None off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return SignalGuard(stop, abort)
