"""Requests from outside the runner thread (bus commands, signals), checked and queued for the runner.

    desk = CommandDesk(runner, status=lambda: {...})
    reply = desk.handle(b'{"command": "gripper", "args": {"name": "omni2"}}')
    # {"ok": True, "error": None, "command": "gripper", "applies": "at the next observe"}

The runner takes queued requests only between adapter calls; the machine decides whether they act at
once (safe points) or are held until the attempt in flight ends; hot swaps wait for the next observe.
The desk answers at once with what will happen, from the runner's state as it reads it then; it
never raises, so no payload can stop the cell.
"""

from __future__ import annotations

import json
import queue
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

from adapters.core.errors import CommandError, ConfigError
from policies.config import model_path

if TYPE_CHECKING:  # pragma: no cover
    from controller.runner import Runner

COMMANDS = ("pause", "resume", "stop", "reset", "gripper", "policy", "status")
MAX_PAYLOAD_BYTES = 8192
"""A command is a few dozen bytes; anything this big is a mistake or an attack."""
SAFE_STATES = ("idle", "observe", "plan", "paused", "done")
_ARGS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {   # command: (required, optional)
    "gripper": (("name",), ()),
    "policy": (("name",), ("model",)),
}
NOW, AFTER_ATTEMPT, NEXT_OBSERVE = "now", "after the attempt in flight", "at the next observe"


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


def parse_command(payload: bytes | str | None) -> Request:
    """The request a payload asks for; CommandError (one line, saying what is allowed) otherwise."""
    if payload is None or len(payload) == 0:
        raise CommandError('empty payload; send {"command": NAME, "args": {...}}')
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise CommandError(f"payload too large: {len(payload)} bytes; at most {MAX_PAYLOAD_BYTES}")
    if isinstance(payload, bytes):
        try:
            payload = payload.decode("utf-8")
        except UnicodeDecodeError:
            raise CommandError("payload is not UTF-8 text") from None
    try:
        body = json.loads(payload)
    except json.JSONDecodeError as exc:
        raise CommandError(f"payload is not JSON: {exc.msg} at char {exc.pos}") from None
    if not isinstance(body, dict):
        raise CommandError(f'payload must be a JSON object {{"command": ..., "args": {{...}}}}, got {type(body).__name__}')
    kind = body.get("command")
    if not isinstance(kind, str):
        raise CommandError(f"'command' must be a string, one of: {', '.join(COMMANDS)}")
    if kind not in COMMANDS:
        raise CommandError(f"unknown command '{kind[:40]}'; known: {', '.join(COMMANDS)}")
    args = body.get("args", {})
    if args is None:
        args = {}
    if not isinstance(args, dict):
        raise CommandError(f"'args' must be a JSON object, got {type(args).__name__}")
    required, optional = _ARGS.get(kind, ((), ()))
    unknown = sorted(set(args) - set(required) - set(optional))
    if unknown:
        allowed = ", ".join(required + optional) or "none"
        raise CommandError(f"{kind}: unknown argument(s) {', '.join(unknown)}; allowed: {allowed}")
    for name in required:
        if name not in args:
            raise CommandError(f"{kind}: missing argument '{name}'")
    for name, value in args.items():
        if value is not None and not isinstance(value, str):
            raise CommandError(f"{kind}: argument '{name}' must be a string, got {type(value).__name__}")
    return Request(kind, dict(args))


class CommandDesk:
    """Checks a command against the runner, queues it, and says whether and when it applies."""

    def __init__(self, runner: "Runner", status: Callable[[], dict[str, Any]]):
        self.runner = runner
        self._status = status

    def handle(self, payload: bytes | str | None) -> dict[str, Any]:
        """The reply body: `ok`, `error`, `command` and, when ok, `applies` (or the status)."""
        try:
            request = parse_command(payload)
        except CommandError as exc:
            return {"ok": False, "error": str(exc), "command": None}
        try:
            return {"ok": True, "error": None, "command": request.kind, **self._act(request)}
        except (CommandError, ConfigError) as exc:
            return {"ok": False, "error": str(exc), "command": request.kind}
        except Exception as exc:  # noqa: BLE001 - a command must never stop the cell
            return {"ok": False, "error": f"internal error: {type(exc).__name__}: {exc}", "command": request.kind}

    def _act(self, request: Request) -> dict[str, Any]:
        r = self.runner
        kind, state, machine = request.kind, r.state, r.machine
        if kind == "status":
            return self._status()
        stopping = r.stopping or bool(machine and machine.end_requested)
        if kind in ("stop", "reset"):
            if stopping:
                return {"applies": "already requested", "state": state}
            r.request(kind)
            return {"applies": NOW if state in SAFE_STATES else AFTER_ATTEMPT, "state": state}
        if stopping:
            raise CommandError(f"{kind}: not allowed now: the trial is ending ({machine.end_requested or 'stop'})")
        if kind == "pause":
            if state == "paused" or (machine and machine.pause_requested):
                return {"applies": "already requested", "state": state}
            r.request("pause")
            return {"applies": NOW if state in SAFE_STATES else AFTER_ATTEMPT, "state": state}
        if kind == "resume":
            if state != "paused" and not (machine and machine.pause_requested):
                raise CommandError(f"resume: not allowed now: the cell is not paused (state {state})")
            r.request("resume")
            return {"applies": NOW, "state": state}
        if kind == "gripper":
            name = r.cell.check_gripper(request.args["name"])
            r.request("gripper", name=name)
            return {"applies": NEXT_OBSERVE, "gripper": name, "state": state}
        if kind == "policy":
            model = request.args.get("model")
            if model is not None and not model_path(model).is_file():
                # checked here so the reply says so; the swap itself would only log its failure
                raise CommandError(f"policy: model file '{model}' not found on the cell's host")
            cfg = r.cell.check_policy(request.args["name"], model)
            r.request("policy", name=request.args["name"], model=request.args.get("model"))
            return {"applies": NEXT_OBSERVE, "policy": cfg.policy.type, "state": state}
        raise CommandError(f"unknown command '{kind}'")
