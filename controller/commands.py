"""Requests from outside the runner thread (bus commands, signals), queued for the runner.

The runner takes them only between adapter calls; the machine decides whether they act at once
(safe points) or are held for the next one; hot swaps wait for the next observe.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Request:
    kind: str                         # pause, resume, stop, reset, gripper, policy
    args: dict[str, Any] = field(default_factory=dict)


class CommandQueue:
    def __init__(self) -> None:
        self._q: queue.SimpleQueue[Request] = queue.SimpleQueue()

    def put(self, kind: str, **args: Any) -> None:
        self._q.put(Request(kind, args))

    def drain(self) -> list[Request]:
        out = []
        while True:
            try:
                out.append(self._q.get_nowait())
            except queue.Empty:
                return out

    def wait(self, timeout_s: float | None = None) -> Request | None:
        try:
            return self._q.get(timeout=timeout_s)
        except queue.Empty:
            return None
