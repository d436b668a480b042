"""What the dashboard knows of each cell, and who is told: a page that opens gets the replay of every
cell (`snapshot`), then each event as it comes (`subscribe`). No zenoh here: the feed hands it decoded
messages; tests hand it their own.

Events are JSON objects with `schema` and `cell`: the bus's own status messages as they came, the
presence lines `graspcell watch --format json` prints, and pictures (`graspcell.frame/1`,
`quality/1`, `depth/1`, `verify/1` descriptions with the image as a `src` data URL). A new page also
gets the frames, depth and verify views of the last attempts (`KEPT_FRAMES`), for its timeline, the
frames a push was planned on among them (`push_number`, where a grasp's frame has `attempt`), and the
summaries that ended the last trials (`KEPT_TRIAL_ENDS`), so that it can count how trials ended.
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from controller.bus import messages as msgs

KEPT_STATES = 40      # the transitions a new page is shown
KEPT_ATTEMPTS = 300   # the outcomes strip and the success-rate plot of a new page
KEPT_FRAMES = 60      # the frames, depth and verify views of the last attempts, for a new page's timeline
                      # (a frame ~50 kB as a data URL: ~6 MB a cell in all)
KEPT_TRIAL_ENDS = 200  # the last summary of each ended trial: how the trials seen ended (bin_clear or not)
HISTORY = (msgs.FRAME, msgs.DEPTH, msgs.VERIFY)   # the pictures kept per attempt
PICTURES = (msgs.FRAME, msgs.QUALITY, msgs.DEPTH, msgs.VERIFY)
DASHBOARD = "graspcell.dashboard/1"   # the dashboard's own word to its pages: the bus connected or not


@dataclass
class Card:
    """One cell as the page is shown it."""

    cell: str
    alive: bool | None = None
    states: deque = field(default_factory=lambda: deque(maxlen=KEPT_STATES))
    attempts: deque = field(default_factory=lambda: deque(maxlen=KEPT_ATTEMPTS))
    summary: dict[str, Any] | None = None
    trial_ends: deque = field(default_factory=lambda: deque(maxlen=KEPT_TRIAL_ENDS))
    pictures: dict[str, dict[str, Any]] = field(default_factory=dict)
    history: dict = field(default_factory=lambda: {s: deque(maxlen=KEPT_FRAMES) for s in HISTORY})

    def take(self, event: dict[str, Any]) -> bool:
        """Keep `event`; False when it is old news (a cache reply after the live message, a repeat)."""
        schema = event["schema"]
        if schema == msgs.STATE:
            return _append_newer(self.states, event)
        if schema == msgs.ATTEMPT:
            return _append_newer(self.attempts, event)
        if schema == msgs.SUMMARY:
            if self.summary is not None and event.get("seq", 0) <= self.summary.get("seq", 0):
                return False
            self.summary = event
            if event.get("done") is True:
                self.trial_ends.append(event)
            return True
        if schema in PICTURES:
            self.pictures[schema] = event
            # a grasp's pictures name its attempt, a push's frame its push (the push has no attempt)
            if schema in self.history and (event.get("attempt") is not None or event.get("push_number") is not None):
                self.history[schema].append(event)
            return True
        if schema == msgs.PRESENCE:
            self.alive = bool(event.get("alive"))
            return True
        return False

    def replay(self) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        if self.alive is not None:
            out.append({"schema": msgs.PRESENCE, "cell": self.cell, "alive": self.alive})
        out += list(self.attempts)
        out += list(self.states)
        out += [s for s in self.trial_ends if s is not self.summary]   # how the earlier trials ended
        if self.summary is not None:
            out.append(self.summary)
        for schema, kept in self.history.items():   # the timeline's, oldest first
            latest = self.pictures.get(schema)
            out += [p for p in kept if p is not latest]
        out += [self.pictures[s] for s in PICTURES if s in self.pictures]
        return out


def _counts(attempts) -> dict[str, Any]:
    """The attempt records kept, grasps and pushes apart (a record with no `kind` is a grasp's)."""
    pushes = [a for a in attempts if a.get("kind") == "push"]
    outcomes: dict[str, int] = {}
    for a in pushes:
        outcomes[str(a.get("outcome"))] = outcomes.get(str(a.get("outcome")), 0) + 1
    return {"attempts": len(attempts) - len(pushes), "pushes": len(pushes), "push_outcomes": outcomes}


def _append_newer(kept: deque, event: dict[str, Any]) -> bool:
    if kept and event.get("seq", 0) <= kept[-1].get("seq", 0):
        return False
    kept.append(event)
    return True


class Board:
    """Every cell's card and the pages listening, under one lock (zenoh calls from several threads)."""

    def __init__(self, queue_size: int = 2000):
        self.cards: dict[str, Card] = {}
        self.bus: dict[str, Any] = {"schema": DASHBOARD, "cell": None, "bus": "starting"}
        self._pages: list[queue.Queue] = []
        self._lock = threading.Lock()
        self._queue_size = queue_size
        self.lost = 0   # events a page was too slow to take

    def take(self, event: dict[str, Any]) -> None:
        cell = event.get("cell")
        if not isinstance(cell, str) or not isinstance(event.get("schema"), str):
            return
        with self._lock:
            card = self.cards.get(cell)
            if card is None or (event["schema"] == msgs.PRESENCE and event.get("alive") and card.alive is False):
                card = self.cards[cell] = Card(cell)   # a new cell, or one that came back: its seqs start over
            if card.take(event):
                self._tell(event)

    def set_bus(self, state: str, **detail: Any) -> None:
        with self._lock:
            self.bus = {"schema": DASHBOARD, "cell": None, "bus": state, **detail}
            self._tell(self.bus)

    def subscribe(self) -> queue.Queue:
        """A page's queue, filled with the replay of every cell first."""
        with self._lock:
            replay = [self.bus] + [e for name in sorted(self.cards) for e in self.cards[name].replay()]
            q: queue.Queue = queue.Queue(len(replay) + self._queue_size)
            for event in replay:
                q.put_nowait(event)
            self._pages.append(q)
        return q

    def unsubscribe(self, q: queue.Queue) -> None:
        with self._lock:
            if q in self._pages:
                self._pages.remove(q)

    def snapshot(self) -> dict[str, Any]:
        """Each cell's latest state, summary and presence (GET /api/cells)."""
        with self._lock:
            return {name: {"alive": c.alive, "state": c.states[-1] if c.states else None,
                           "summary": c.summary, **_counts(c.attempts),
                           "trials_ended": len(c.trial_ends),
                           "trials_bin_clear": sum(s.get("reason") == "bin_clear" for s in c.trial_ends)}
                    for name, c in sorted(self.cards.items())}

    def _tell(self, event: dict[str, Any]) -> None:
        for q in self._pages:
            try:
                q.put_nowait(event)
            except queue.Full:
                self.lost += 1
