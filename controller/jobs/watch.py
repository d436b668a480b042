"""`graspcell watch [--cell ID] [--format table|json]`: the status streams of one or all cells.

    graspcell watch                         # live table of every cell on the local hub
    graspcell watch --cell cell0 --format json | jq .state
    graspcell watch --connect tcp/10.0.0.5:7447 --for 60
    graspcell watch --connect tls/10.0.0.5:7447 --tls-ca ca.pem --tls-cert me.pem --tls-key me.key

`table` redraws a rich table (state, trial, attempt, gripper, policy, the last outcomes, the running
summary, alive or gone); pushes (`[policy] push`) are shown apart from grasp attempts: `push:moved`
among the last outcomes, `push N` in the attempt column while the cell pushes, and a pushes column
(the summary's count, with the outcomes of that trial's pushes this watcher saw); `json` prints every message as one JSON line, plus a `graspcell.presence/1`
line when a cell's liveliness token appears or disappears. Late joiners first ask each cell's cache
for its last state and summary. Ctrl-C ends it (exit 0).

Every message is checked against the contract before it is kept or printed (messages.decode_status:
the envelope's types, each known field's, finite numbers, a size bound): a rogue peer's message
is dropped with one log line (at most one every 5 s, with the count), never a crash.
"""

from __future__ import annotations

import json
import queue
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import structlog

from controller.bus import messages as msgs

_TICK_S = 0.25
log = structlog.get_logger("graspcell.watch")


@dataclass
class CellView:
    """What the watcher knows of one cell."""

    cell: str
    alive: bool | None = None
    state: dict[str, Any] | None = None
    summary: dict[str, Any] | None = None
    outcomes: list[str] = field(default_factory=list)   # the last few, newest last; a push's as push:<outcome>
    # trial -> push outcome -> count, from the push records seen (the summary counts pushes, not their outcomes)
    push_outcomes: dict[Any, dict[str, int]] = field(default_factory=dict)

    def take(self, message: dict[str, Any]) -> None:
        schema = message.get("schema")
        if schema == msgs.STATE and _newer(message, self.state):
            self.state = message
        elif schema == msgs.SUMMARY and _newer(message, self.summary):
            self.summary = message
        elif schema == msgs.ATTEMPT:
            outcome = str(message.get("outcome"))
            if is_push(message):
                seen = self.push_outcomes.setdefault(message.get("trial"), {})
                seen[outcome] = seen.get(outcome, 0) + 1
                outcome = f"push:{outcome}"
            self.outcomes = (self.outcomes + [outcome])[-6:]
        elif schema == msgs.PRESENCE:
            self.alive = bool(message.get("alive"))


def is_push(message: dict[str, Any]) -> bool:
    """An attempt record is a push's only when it says so: a reader that finds no `kind` (a cell from
    before pushes) reads a grasp (docs/bus.md)."""
    return message.get("kind") == "push"


def _newer(message: dict[str, Any], current: dict[str, Any] | None) -> bool:
    # the cache reply and a live publication can arrive in either order
    return current is None or message.get("seq", 0) >= current.get("seq", 0)


def watch(*, connect: list[str], cell: str | None = None, fmt: str = "table", mode: str = "client",
          duration_s: float | None = None, count: int | None = None, out=None, width: int | None = None,
          on_ready: Callable[[], None] | None = None, tls=None) -> int:
    """Runs until Ctrl-C, `duration_s` or `count` messages printed; returns how many it printed. `tls`
    from `bus_security.client_tls`."""
    from controller.bus.session import BusSession, client_plan, keys

    out = out or sys.stdout
    inbox: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
    target = cell or "*"
    views: dict[str, CellView] = {}
    printed = 0
    drops = msgs.DropLog(log)
    with BusSession.open(client_plan(connect, mode, tls=tls), name="watch") as bus:
        bus.subscriber(keys.status(target), lambda s: _queue_payload(inbox, s.payload.to_bytes(), drops, str(s.key_expr)))
        bus.liveliness_subscriber(keys.alive(target), lambda s: inbox.put(presence_message(s)))
        for reply in bus.session.get(keys.status(target), timeout=2.0):   # the caches: last state, summary
            if reply.ok is not None:
                _queue_payload(inbox, reply.ok.payload.to_bytes(), drops, str(reply.ok.key_expr))
        if on_ready:
            on_ready()
        deadline = None if duration_s is None else time.monotonic() + duration_s
        live = _Table(views, out, width) if fmt == "table" else None
        try:
            if live:
                live.start()
            while (deadline is None or time.monotonic() < deadline) and (count is None or printed < count):
                try:
                    message = inbox.get(timeout=_TICK_S)
                except queue.Empty:
                    continue
                name = message.get("cell")
                if not isinstance(name, str):
                    continue
                views.setdefault(name, CellView(name)).take(message)
                printed += 1
                if live:
                    live.refresh()
                else:
                    out.write(json.dumps(message, separators=(",", ":")) + "\n")
                    out.flush()
        except KeyboardInterrupt:
            pass
        finally:
            if live:
                live.stop()
    drops.close()
    return printed


def _queue_payload(inbox: queue.SimpleQueue, payload: bytes, drops: msgs.DropLog | None = None, key: str = "") -> None:
    try:
        inbox.put(msgs.decode_status(payload))
    except (ValueError, UnicodeDecodeError) as exc:   # not what the contract allows: dropped, told once
        if drops is not None:
            drops.drop(key, str(exc))


def presence_message(sample) -> dict[str, Any]:
    """The `graspcell.presence/1` line of a liveliness sample: a cell's token appeared or went (also
    what the dashboard's board is told)."""
    import zenoh

    from controller.bus.session import keys

    return {"schema": msgs.PRESENCE, "cell": keys.cell_of(sample.key_expr),
            "alive": sample.kind == zenoh.SampleKind.PUT, "t": round(time.time(), 6)}


class _Table:
    """The live terminal table (rich); redrawn at most every tick."""

    def __init__(self, views: dict[str, CellView], out, width: int | None = None):
        from rich.console import Console
        from rich.live import Live

        self.views = views
        self._live = Live(self._render(), console=Console(file=out, width=width), refresh_per_second=4, transient=False)

    def start(self) -> None:
        self._live.start()

    def stop(self) -> None:
        self._live.update(self._render())
        self._live.stop()

    def refresh(self) -> None:
        self._live.update(self._render())

    def _render(self):
        from rich.table import Table

        table = Table(title="graspcell cells", expand=False,
                      caption="now: the current trial's state; summary: of the trial it names (after a "
                              "trial ends, that one's until the next attempt finishes)")
        # the state is the trial running now, the summary the last one published: at a trial's start
        # that is still the previous trial's, so each group says which trial it is of
        for name in ("cell", "alive", "now: trial", "state", "attempt", "gripper", "policy", "last outcomes",
                     "summary of", "attempts", "success", "pushes", "MPPH", "left", "end"):
            table.add_column(name)
        for name in sorted(self.views):
            v = self.views[name]
            s, m = v.state or {}, v.summary or {}
            rate = f"{100 * m['success_rate']:.0f}%" if isinstance(m.get("success_rate"), (int, float)) else ""
            alive = {True: "[green]yes[/]", False: "[red]gone[/]", None: "?"}[v.alive]
            table.add_row(name, alive, _s(s.get("trial")), _s(s.get("state")), _in_flight(s),
                          _s(s.get("gripper")), _s(s.get("policy")), " ".join(v.outcomes),
                          _summary_of(s, m), _s(m.get("attempts")), rate, _pushes(v, m),
                          f"{m['mpph']:.0f}" if isinstance(m.get("mpph"), (int, float)) else "",
                          _s(m.get("objects_left")), _s(m.get("reason")) if m.get("done") else "")
        return table


def _in_flight(state: dict[str, Any]) -> str:
    # during a push `attempt` is null and `push` numbers it (pushes are counted apart from attempts)
    if state.get("state") == "push" and state.get("push") is not None:
        return f"push {state['push']}"
    return _s(state.get("attempt"))


def _pushes(view: CellView, summary: dict[str, Any]) -> str:
    """The summary's trial's pushes, with the outcomes of those this watcher saw (`2 (moved 1, no_move 1)`);
    blank for a cell whose summary has no `pushes` (one from before pushes)."""
    if summary.get("pushes") is None:
        return ""
    seen = view.push_outcomes.get(summary.get("trial"), {})
    by = ", ".join(f"{k} {n}" for k, n in sorted(seen.items()))
    return f"{summary['pushes']}" + (f" ({by})" if by else "")


def _summary_of(state: dict[str, Any], summary: dict[str, Any]) -> str:
    trial = summary.get("trial")
    if trial is None:
        return ""
    if state.get("trial") is not None and trial != state.get("trial"):
        return f"trial {trial} (previous)"
    return f"trial {trial}" + (" (ended)" if summary.get("done") else " (this one)")


def _s(value: Any) -> str:
    return "" if value is None else str(value)
