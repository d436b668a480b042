"""The cell on the bus, as a listener: status streams out, commands in; no state knows it exists.

    commands = CommandQueue()
    with BusSession.open(cfg.bus, name=cfg.cell.id) as bus:
        runner = Runner(cell, listeners=[BusPublisher(bus, cfg, commands)], commands=commands)
        runner.run()

On run start it declares the status publishers, the `cmd` and `info` queryables, a queryable over
`status/**` that answers late joiners with the last message of each status key, and the liveliness
token `alive`. Publishing happens on the runner thread, right after the transition it reports; the
queryables answer on zenoh's threads and read only what the runner thread published: the last
message of each key (under a lock) and the runner's latest `CycleView` (`commands.latest()`).
Pictures (frames, quality maps, verify views) are another listener's: controller/listeners/frames.py.
"""

from __future__ import annotations

import os
import platform
import threading
import time
from importlib import metadata
from typing import Any

import structlog
import zenoh

from controller.bus import messages as msgs
from controller.bus.session import BusSession, Publisher, json_encoding, keys
from controller.cycle.commands import CommandDesk, CommandQueue
from controller.cycle.listener import CycleListener, CycleView
from controller.cycle.records import Attempt, PushAttempt

log = structlog.get_logger("graspcell.bus")


class BusPublisher(CycleListener):
    def __init__(self, bus: BusSession, cfg, commands: CommandQueue):
        self.bus = bus
        self.bus_cfg = cfg.bus
        self.cell = cfg.cell.id
        self.seq = msgs.Sequencer()
        self.commands = commands
        self.desk: CommandDesk | None = None   # on run start: its signature check reads [bus.tls] ca
        self._pubs: dict[str, Publisher] = {}
        self._last: dict[str, dict[str, Any]] = {}   # status key -> its last message (late joiners)
        self._lock = threading.Lock()
        self._versions: dict[str, str] = {}
        self._started_t = 0.0
        self._put_errors = 0
        self.published = 0

    # ------------------------------------------------------------ lifecycle
    def on_run_start(self, view: CycleView) -> None:
        from controller.listeners.results import code_version

        self._started_t = time.time()
        self._versions = {"graspcell": code_version(), "python": platform.python_version(),
                          "eclipse-zenoh": _version("eclipse-zenoh"),
                          "python-statemachine": _version("python-statemachine")}
        c = self.cell
        self.desk = CommandDesk(self.commands, self._status, verify=self._command_check())
        for key in (keys.state(c), keys.attempt(c), keys.summary(c)):
            self._pubs[key] = self.bus.publisher(key, reliable=True)
        self.bus.queryable(keys.cmd(c), self._on_cmd)
        self.bus.queryable(keys.info(c), self._on_info)
        self.bus.queryable(keys.status(c), self._on_status_query)
        if self.bus.connected() and self.bus.alive(c, timeout_s=0.3):
            # two cells with one id would answer each other's commands and interleave their seqs
            log.warning("another cell with this id is already on the bus; give each cell its own [cell] id",
                        cell=c)
        self.bus.token(keys.alive(c))   # last: once it is seen, the queryables are there too
        if self.bus_cfg.match_wait_s > 0 and self.bus.connected():
            matched = self.bus.wait_matched(self._pubs[keys.state(c)], self.bus_cfg.match_wait_s)
            log.debug("state subscribers", matched=matched)

    def _command_check(self):
        """With `[bus] commanders`, every command must be signed by one of them: Zenoh's ACL (the first gate)
        names a peer by the first CN of its certificate and sees only the neighbour link (docs/bus.md)."""
        if not self.bus_cfg.commanders:
            return None
        from controller.bus.signing import CommandVerifier

        return CommandVerifier.from_files(self.cell, self.bus_cfg.tls.ca, self.bus_cfg.commanders).check

    def on_run_end(self, view: CycleView, totals: dict[str, Any]) -> None:
        log.debug("bus publisher done", published=self.published, put_errors=self._put_errors)

    # ------------------------------------------------------------ status out
    def on_trial_start(self, view: CycleView) -> None:
        self._publish_state(view, event="trial_start", prev=None, state=view.state)

    def on_transition(self, view: CycleView, event: str, source: str, target: str) -> None:
        self._publish_state(view, event=event, prev=source, state=target)

    def on_attempt(self, view: CycleView, attempt: Attempt | PushAttempt) -> None:
        key = keys.attempt(self.cell)
        self._put(key, msgs.attempt_message(self.cell, self.seq.next(key), attempt.json), msgs.ATTEMPT)

    on_push = on_attempt   # the same key: a push is an attempt record with kind "push"

    def on_summary(self, view: CycleView, summary: dict[str, Any]) -> None:
        key = keys.summary(self.cell)
        self._put(key, msgs.summary_message(self.cell, self.seq.next(key), summary), msgs.SUMMARY)

    def _publish_state(self, view: CycleView, *, event: str | None, prev: str | None, state: str) -> None:
        key = keys.state(self.cell)
        message = msgs.state_message(
            self.cell, self.seq.next(key), state=state, prev=prev, event=event,
            attempt=view.attempt, push=view.push, gripper=view.gripper, policy=view.policy,
            trial=view.trial, objects_left=view.objects_left, pending=view.pending)
        self._put(key, message, msgs.STATE)

    def _put(self, key: str, message: dict[str, Any], schema: str) -> None:
        with self._lock:
            self._last[key] = message
        try:
            self._pubs[key].put(msgs.encode(message), schema=schema)
            self.published += 1
        except zenoh.ZError as exc:  # an observer's failure must not stop the cycle
            self._put_errors += 1
            if self._put_errors == 1:
                log.error("bus publish failed", key=key, error=str(exc).splitlines()[0])

    # ------------------------------------------------------------ queries in (zenoh threads)
    def _on_cmd(self, query: zenoh.Query) -> None:
        key = keys.cmd(self.cell)
        if str(query.key_expr) != key:
            # a wildcard query (graspcell/**) reaches this queryable too, but [bus] commanders' access
            # control guards only the exact cmd keys: so only those command (bus_security.access_control)
            body = {"ok": False, "command": None,
                    "error": f"commands go to the exact key {key}, not to '{query.key_expr}'"}
        else:
            payload = query.payload.to_bytes() if query.payload is not None else None
            body = self.desk.handle(payload)
        self._reply(query, key, body)   # first: nothing after this can cost the reply
        if body["ok"]:
            log.info("command", cell=self.cell, command=body["command"], applies=body.get("applies"))
        else:
            log.warning("command refused", cell=self.cell, command=body.get("command"), error=body["error"])

    def _on_info(self, query: zenoh.Query) -> None:
        key = keys.info(self.cell)
        message = msgs.info_message(
            # the live config: the cell's, which follows both hot swaps
            self.cell, self.seq.next(key), config=self.commands.latest().cfg.to_dict(), versions=self._versions,
            keys={"state": keys.state(self.cell), "attempt": keys.attempt(self.cell),
                  "summary": keys.summary(self.cell), "frames": keys.frames(self.cell),
                  "quality": keys.quality(self.cell), "verify": keys.verify_views(self.cell),
                  "cmd": keys.cmd(self.cell), "info": key, "alive": keys.alive(self.cell)},
            pid=os.getpid(), started_t=self._started_t, publish_frames=self.bus_cfg.publish_frames,
            publish_maps=self.bus_cfg.publish_maps)
        query.reply(key, msgs.encode(message), encoding=json_encoding(msgs.INFO))

    def _on_status_query(self, query: zenoh.Query) -> None:
        with self._lock:
            last = dict(self._last)
        schemas = {keys.state(self.cell): msgs.STATE, keys.attempt(self.cell): msgs.ATTEMPT,
                   keys.summary(self.cell): msgs.SUMMARY}
        for key, message in last.items():
            if zenoh.KeyExpr(key).intersects(query.key_expr):
                query.reply(key, msgs.encode(message),
                            encoding=json_encoding(schemas[key]))

    def _reply(self, query: zenoh.Query, key: str, body: dict[str, Any]) -> None:
        message = msgs.reply_message(self.cell, self.seq.next(key), **body)
        query.reply(key, msgs.encode(message), encoding=json_encoding(msgs.REPLY))

    def _status(self) -> dict[str, Any]:
        view = self.commands.latest()
        with self._lock:
            summary = self._last.get(keys.summary(self.cell))
        return {"state": view.state, "trial": view.trial, "attempt": view.attempt,
                "gripper": view.gripper, "policy": view.policy, "objects_left": view.objects_left,
                "pending": view.pending, "summary": summary}


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"
