"""Requests from outside the runner thread (bus commands, signals, listeners), checked and queued for the runner.

    commands = CommandQueue()                       # the runner's mailbox: requests in, snapshots out
    desk = CommandDesk(commands, status=lambda: {...})
    reply = desk.handle(b'{"command": "gripper", "args": {"name": "omni2"}}')
    # {"ok": True, "error": None, "command": "gripper", "applies": "at the next observe"}

One table, `TABLE`, says for each command its arguments, how the desk answers it (from the runner's
latest published `CycleView`, on whatever thread asks) and what it does on the runner thread. The
runner takes queued requests only between adapter calls; the machine decides whether they act at
once (its declared safe points) or are held until the attempt in flight ends; hot swaps wait for the
next observe. The desk answers at once with what will happen; it never raises, so no payload can
stop the cell.
"""

from __future__ import annotations

import json
import queue
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Protocol

from adapters.base import SceneOracle
from adapters.core.errors import CommandError, ConfigError, ModelFileError
from adapters.core.profiles import check_finger_config
from controller.config.compose import Config
from controller.cycle.machine import PickCycle
from policies.config import model_path

if TYPE_CHECKING:  # pragma: no cover
    from controller.cycle.listener import CycleView

MAX_PAYLOAD_BYTES = 8192
"""A command is a few dozen bytes; anything this big is a mistake or an attack."""
MAX_DEPTH = 16
"""A command nests two deep (the object, its args); checked on the bytes before decoding, so no payload
reaches the recursive decoder deep enough to raise RecursionError."""
NOW, AFTER_ATTEMPT, NEXT_OBSERVE = "now", "after the attempt in flight", "at the next observe"
ALREADY = "already requested"


@dataclass(frozen=True)
class Request:
    kind: str                         # pause, resume, stop, reset, gripper, policy
    args: dict[str, Any] = field(default_factory=dict)
    auth: Any = None                  # the payload's signature, as sent (controller/bus/signing.py)


class CommandQueue:
    """The runner's mailbox, safe from any thread: requests go in (`put`), and the runner thread
    publishes its latest `CycleView` for those outside to read (`latest`)."""

    def __init__(self) -> None:
        self._q: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self._view: CycleView | None = None
        self.abort_requested = threading.Event()
        """Set by `abort()`: the runner stops at once, wherever it waits (controller/cycle/bounded.py)."""

    def put(self, kind: str, **args: Any) -> None:
        self._q.put(Request(kind, args))

    def stop(self) -> None:
        """End the run at the next safe point, the attempt in flight finished (what a first signal asks)."""
        self.put("stop")

    def abort(self) -> None:
        """Stop at once: the runner raises `Aborted` at its next check, within a tenth of a second even
        while it waits on an adapter call (what a second signal asks). Safe from a signal handler."""
        self.abort_requested.set()
        self.put("stop")   # wakes a paused runner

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

    def publish(self, view: CycleView) -> None:
        """Runner thread: the cycle as it is now (one reference assignment: readers see the old or the new)."""
        self._view = view

    def latest(self) -> CycleView | None:
        """The runner's last published view; None before the run started."""
        return self._view


# ---------------------------------------------------------------- the checks (pure: any thread)


def model_dirs(cfg: Config) -> list[Path]:
    """The directories a `policy` command may take a model from, resolved: `[bus] model_dirs` and the
    directory of the configured `[policy] model`."""
    dirs = [model_path(d).resolve() for d in cfg.bus.model_dirs]
    configured = getattr(cfg.policy, "model", "")
    if isinstance(configured, str) and configured:
        dirs.append(model_path(configured).resolve().parent)
    return list(dict.fromkeys(dirs))


def check_model(cfg: Config, model: str) -> Path:
    """The resolved path of `model` when it is a graspcell model (weights + sidecar, header read, torch
    not imported) inside one of `model_dirs(cfg)`; CommandError (one line) otherwise. A path outside
    them gets the same answer whether or not it exists, so a client cannot probe the file system."""
    dirs = model_dirs(cfg)
    try:
        path = model_path(model).resolve()
        inside = any(path.is_relative_to(d) for d in dirs)
        side = path.with_suffix(".json").resolve() if inside else path
        inside = inside and path.is_file() and any(side.is_relative_to(d) for d in dirs)
    except (OSError, RuntimeError, ValueError):   # a symlink loop, a NUL byte
        inside = False
    if not inside:
        where = ", ".join(str(d) for d in dirs) or "none"
        raise CommandError(f"policy: model '{_shown(model, 200)}' not found in the cell's model directories "
                           f"({where}; set [bus] model_dirs)")
    from policies.fcn.model_file import check_model_file

    try:
        check_model_file(path)
    except ModelFileError as exc:
        raise CommandError(f"policy: {exc}") from None
    return path


def check_policy(cfg: Config, name: Any, model: Any = None) -> Config:
    """The config a policy swap of `cfg` would run with; ConfigError or CommandError (the reply's
    one line) when the cell could not make the swap: not a policy, a section that does not validate,
    a learned policy without a model or with one that is not a graspcell model inside the cell's
    model directories, a policy the world cannot serve (ground truth on a cell without it). The
    keys the new type shares with the running one (a model, `min_score`) are kept (`Config.derive`)."""
    from controller.config import registry

    if not isinstance(name, str):
        raise ConfigError(f"policy name: must be a string; known: {', '.join(registry.policies.names())}")
    if model is not None and not isinstance(model, str):
        raise ConfigError("policy model: must be a path string")
    changes: dict[str, Any] = {"type": name}
    if model is not None:
        changes["model"] = str(check_model(cfg, model))
    new = cfg.derive({"policy": changes}, source="policy command")
    world_class = registry.worlds.entry(cfg.world.type).factory_for(None)
    if new.policy.needs_scene_truth and not issubclass(world_class, SceneOracle):
        raise ConfigError(f"policy: '{name}' reads the simulator's ground truth; world '{cfg.world.type}' has none")
    if "model" in type(new.policy).model_fields:
        if not new.policy.model:
            raise ConfigError(f"policy: '{name}' needs a model: give model=PATH (a .safetensors file)")
        if model is None:   # the kept model: checked as a new one would be
            check_model(cfg, new.policy.model)
    return new


# ---------------------------------------------------------------- the table


class Steerable(Protocol):
    """What a command acts on, on the runner thread (controller.cycle.runner.Runner)."""

    @property
    def cfg(self) -> Config: ...

    def send(self, event: str, **data: Any) -> None:
        """An event for the machine (TransitionNotAllowed when it does not apply in this state)."""

    def stop_run(self) -> None:
        """End the run with this trial."""

    def hold_gripper(self, name: str) -> None:
        """Swap the gripper at the next observe."""

    def hold_policy(self, cfg: Config) -> None:
        """Swap the policy at the next observe, to run with `cfg`."""


Answer = tuple["dict[str, Any] | None", dict[str, Any]]
"""The desk's answer: the args to queue (None: nothing to queue) and the reply's fields."""


@dataclass(frozen=True)
class Command:
    name: str
    required: tuple[str, ...] = ()
    optional: tuple[str, ...] = ()
    answer: Callable[["CycleView", dict[str, Any]], Answer] | None = None   # None: the desk's status
    apply: Callable[[Steerable, dict[str, Any]], None] | None = None        # None: nothing to do


def _applies(view: "CycleView") -> str:
    return NOW if view.state in PickCycle.SAFE_POINTS else AFTER_ATTEMPT


def _refuse_if_ending(view: "CycleView", kind: str) -> None:
    if view.ending:
        raise CommandError(f"{kind}: not allowed now: the trial is ending ({view.end_requested or 'stop'})")


def _answer_end(view: "CycleView", args: dict[str, Any]) -> Answer:   # stop, reset
    if view.ending:
        return None, {"applies": ALREADY, "state": view.state}
    return {}, {"applies": _applies(view), "state": view.state}


def _answer_pause(view: "CycleView", args: dict[str, Any]) -> Answer:
    _refuse_if_ending(view, "pause")
    if view.state == "paused" or view.pause_requested:
        return None, {"applies": ALREADY, "state": view.state}
    return {}, {"applies": _applies(view), "state": view.state}


def _answer_resume(view: "CycleView", args: dict[str, Any]) -> Answer:
    _refuse_if_ending(view, "resume")
    if view.state != "paused" and not view.pause_requested:
        raise CommandError(f"resume: not allowed now: the cell is not paused (state {view.state})")
    return {}, {"applies": NOW, "state": view.state}


def _answer_gripper(view: "CycleView", args: dict[str, Any]) -> Answer:
    _refuse_if_ending(view, "gripper")
    name = check_finger_config(args["name"])
    return {"name": name}, {"applies": NEXT_OBSERVE, "gripper": name, "state": view.state}


def _answer_policy(view: "CycleView", args: dict[str, Any]) -> Answer:
    _refuse_if_ending(view, "policy")
    # checked in full here so the reply says so (the swap itself would only log its failure, after
    # loading torch and the weights); the swap then loads the very file checked
    cfg = check_policy(view.cfg, args["name"], args.get("model"))
    model = getattr(cfg.policy, "model", None) if args.get("model") is not None else None
    return {"name": args["name"], "model": model}, {"applies": NEXT_OBSERVE, "policy": cfg.policy.type,
                                                    "state": view.state}


def _apply_stop(cycle: Steerable, args: dict[str, Any]) -> None:
    cycle.stop_run()
    cycle.send("stop", reason="stopped")


TABLE: dict[str, Command] = {c.name: c for c in (
    Command("pause", answer=_answer_pause, apply=lambda c, a: c.send("pause")),
    Command("resume", answer=_answer_resume, apply=lambda c, a: c.send("resume")),
    Command("stop", answer=_answer_end, apply=_apply_stop),
    Command("reset", answer=_answer_end, apply=lambda c, a: c.send("stop", reason="reset")),
    Command("gripper", ("name",), answer=_answer_gripper,
            apply=lambda c, a: c.hold_gripper(check_finger_config(a.get("name")))),
    Command("policy", ("name",), ("model",), answer=_answer_policy,
            apply=lambda c, a: c.hold_policy(check_policy(c.cfg, a.get("name"), a.get("model")))),
    Command("status"),
)}
COMMANDS = tuple(TABLE)


_TOKENS = re.compile(rb'\\.|["\[\]{}]', re.DOTALL)   # an escape pair, a quote, a bracket


def nesting_depth(data: bytes, limit: int = MAX_DEPTH) -> int:
    """How deep the JSON text `data` nests arrays and objects (brackets inside strings do not count),
    without decoding it, in one linear pass; stops counting once past `limit`."""
    depth = deepest = 0
    in_string = False
    for m in _TOKENS.finditer(data):
        token = m.group()
        if token == b'"':
            in_string = not in_string
        elif in_string or len(token) == 2:
            continue
        elif token in (b"[", b"{"):
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > limit:
                    break
        else:
            depth -= 1
    return deepest


def _shown(text: Any, limit: int = 40) -> str:
    """A client's string for a one-line reply: cut to `limit` characters, control characters escaped."""
    return repr(str(text)[:limit])[1:-1]


class _DuplicateKey(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def parse_command(payload: bytes | str | None) -> Request:
    """The request a payload asks for; CommandError (one line, saying what is allowed) otherwise.
    Size and nesting are bounded before the payload is decoded; a key given twice (at any level) is
    refused, not taken as the last one."""
    if payload is None or len(payload) == 0:
        raise CommandError('empty payload; send {"command": NAME, "args": {...}}')
    if isinstance(payload, str):
        if len(payload) > MAX_PAYLOAD_BYTES:   # at least this many bytes: refuse before encoding
            raise CommandError(f"payload too large: {len(payload)} characters; at most {MAX_PAYLOAD_BYTES} bytes")
        try:
            payload = payload.encode("utf-8")
        except UnicodeEncodeError:
            raise CommandError("payload is not UTF-8 text") from None
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise CommandError(f"payload too large: {len(payload)} bytes; at most {MAX_PAYLOAD_BYTES}")
    if nesting_depth(payload) > MAX_DEPTH:
        raise CommandError(f"payload nested deeper than {MAX_DEPTH} levels; a command nests 2")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError:
        raise CommandError("payload is not UTF-8 text") from None
    try:
        body = json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        raise CommandError(f"duplicate key '{_shown(exc)}' in payload; give each key once") from None
    except json.JSONDecodeError as exc:
        raise CommandError(f"payload is not JSON: {exc.msg} at char {exc.pos}") from None
    except (ValueError, RecursionError) as exc:   # e.g. an integer past Python's digit limit
        raise CommandError(f"payload is not JSON: {str(exc).splitlines()[0][:80]}") from None
    if not isinstance(body, dict):
        raise CommandError(f'payload must be a JSON object {{"command": ..., "args": {{...}}}}, got {type(body).__name__}')
    kind = body.get("command")
    if not isinstance(kind, str):
        raise CommandError(f"'command' must be a string, one of: {', '.join(COMMANDS)}")
    if kind not in COMMANDS:
        raise CommandError(f"unknown command '{_shown(kind)}'; known: {', '.join(COMMANDS)}")
    args = body.get("args", {})
    if args is None:
        args = {}
    if not isinstance(args, dict):
        raise CommandError(f"'args' must be a JSON object, got {type(args).__name__}")
    required, optional = TABLE[kind].required, TABLE[kind].optional
    unknown = sorted(set(args) - set(required) - set(optional))
    if unknown:
        allowed = ", ".join(required + optional) or "none"
        raise CommandError(f"{kind}: unknown argument(s) {', '.join(_shown(u) for u in unknown)}; allowed: {allowed}")
    for name in required:
        if name not in args:
            raise CommandError(f"{kind}: missing argument '{name}'")
    for name, value in args.items():
        if value is not None and not isinstance(value, str):
            raise CommandError(f"{kind}: argument '{name}' must be a string, got {type(value).__name__}")
    return Request(kind, dict(args), body.get("auth"))


Verify = Callable[[str, "dict[str, Any]", Any], "str | None"]
"""Who may command: (command, args, auth) -> None, or the refusal (signing.CommandVerifier.check)."""


class CommandDesk:
    """Checks a command against the runner's latest view, queues it, and says whether and when it applies.
    With `verify` (a cell with `[bus] commanders`), a command is first checked for its signature."""

    def __init__(self, commands: CommandQueue, status: Callable[[], dict[str, Any]], verify: Verify | None = None):
        self.commands = commands
        self._status = status
        self._verify = verify

    def handle(self, payload: bytes | str | None) -> dict[str, Any]:
        """The reply body: `ok`, `error`, `command` and, when ok, `applies` (or the status)."""
        try:
            request = parse_command(payload)
        except CommandError as exc:
            return {"ok": False, "error": str(exc), "command": None}
        except Exception as exc:  # noqa: BLE001 - no payload may go unanswered
            return {"ok": False, "error": f"internal error: {type(exc).__name__}", "command": None}
        try:
            refused = self._verify(request.kind, request.args, request.auth) if self._verify else None
            if refused:
                return {"ok": False, "error": refused, "command": request.kind}
            return {"ok": True, "error": None, "command": request.kind, **self._act(request)}
        except (CommandError, ConfigError) as exc:
            return {"ok": False, "error": str(exc), "command": request.kind}
        except Exception as exc:  # noqa: BLE001 - a command must never stop the cell
            return {"ok": False, "error": f"internal error: {type(exc).__name__}: {exc}", "command": request.kind}

    def _act(self, request: Request) -> dict[str, Any]:
        command = TABLE[request.kind]
        if command.answer is None:
            return self._status()
        view = self.commands.latest()
        if view is None:
            raise CommandError(f"{request.kind}: not allowed now: the cell is starting")
        queued, reply = command.answer(view, request.args)
        if queued is not None:
            self.commands.put(request.kind, **queued)
        return reply
