"""Adapter calls bounded in time.

No state machine can interrupt a call that blocks, so every adapter call goes through one worker
thread and the runner waits at most the state's bound for it. Calls run one at a time, in order:
a call that overran keeps the worker busy and the next call queues behind it (its own bound still
applies), so an adapter is never entered by two threads at once.
"""

from __future__ import annotations

import itertools
import os
import queue
import threading
from typing import Any, Callable

from adapters.core.errors import AdapterError, AdapterTimeout

_STOP = object()


def pin_current_thread(cpu: int | str | None) -> set[int] | None:
    """Pin the calling thread (not the process) to `cpu` (`auto`: the lowest allowed); returns the
    mask it had, to restore."""
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        return None
    old = os.sched_getaffinity(0)
    if cpu == "auto":
        cpu = min(old)
    if cpu not in old:
        from adapters.core.errors import ConfigError

        raise ConfigError(f"cycle.pin_cpu: CPU {cpu} is not available; allowed: {', '.join(map(str, sorted(old)))}")
    os.sched_setaffinity(0, {cpu})
    return old


class BoundedCaller:
    """`pin_cpu`: run the worker on that CPU. With the runner thread pinned to the same CPU, a
    hand-off is a switch on one CPU instead of waking an idle one (~0.3 ms on this VM's vCPUs);
    threads the adapters start inherit the pin (a torch policy would lose its other cores)."""

    def __init__(self, name: str = "adapter-calls", pin_cpu: int | None = None):
        self._pin_cpu = pin_cpu
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._ids = itertools.count(1)
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def call(self, timeout_s: float, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """`fn(*args, **kwargs)` on the worker; AdapterTimeout past `timeout_s`, AdapterError if it raised."""
        call_id = next(self._ids)
        self._requests.put((call_id, fn, args, kwargs))
        while True:
            try:
                rid, ok, value = self._results.get(timeout=timeout_s)
            except queue.Empty:
                raise AdapterTimeout(f"{_name(fn)} did not return within {timeout_s:g} s") from None
            if rid != call_id:
                continue  # the late answer of a call that already timed out
            if ok:
                return value
            if isinstance(value, AdapterError):
                raise value
            raise AdapterError(f"{_name(fn)}: {type(value).__name__}: {value}") from value

    def call_all(self, timeout_s: float, calls) -> list[Any]:
        """Several calls `(fn, *args)` made in order in one hand-off (one bound for all); their results.
        The first that raises ends the batch, and the error names it."""
        return self.call(timeout_s, _in_order, calls)

    def close(self) -> None:
        self._requests.put(_STOP)

    def _work(self) -> None:
        pin_current_thread(self._pin_cpu)
        while True:
            item = self._requests.get()
            if item is _STOP:
                return
            call_id, fn, args, kwargs = item
            try:
                self._results.put((call_id, True, fn(*args, **kwargs)))
            except BaseException as exc:  # noqa: BLE001 - reported to the caller, who routes it to fault
                self._results.put((call_id, False, exc))


def _in_order(calls) -> list[Any]:
    results = []
    for fn, *args in calls:
        try:
            results.append(fn(*args))
        except AdapterError:
            raise
        except Exception as exc:
            raise AdapterError(f"{_name(fn)}: {type(exc).__name__}: {exc}") from exc
    return results


def _name(fn: Callable[..., Any]) -> str:
    owner = getattr(fn, "__self__", None)
    if owner is not None:
        return f"{type(owner).__name__}.{fn.__name__}"
    return getattr(fn, "__qualname__", repr(fn))
