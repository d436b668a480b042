"""The bus payloads (docs/bus.md#payloads): UTF-8 JSON objects whose `schema` names kind and major version.

    seq = Sequencer()
    msg = state_message("cell0", seq.next(STATE_KEY), state="plan", prev="observe", event="observed", ...)
    payload = encode(msg)

Every message carries `schema, cell, seq, t`. Readers ignore unknown fields, so a new field keeps the
version; a renamed, removed or re-meant field bumps it (and gets a new golden file in tests/golden/).
No zenoh here: these are plain dicts, testable and reusable by any transport.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any, Mapping

STATE = "graspcell.state/1"
ATTEMPT = "graspcell.attempt/1"
SUMMARY = "graspcell.summary/1"
REPLY = "graspcell.reply/1"
INFO = "graspcell.info/1"
PRESENCE = "graspcell.presence/1"   # what `watch --format json` prints when a cell joins or leaves
# the descriptions of published pictures, in each image sample's attachment (docs/bus.md#frames-and-maps)
FRAME = "graspcell.frame/1"
QUALITY = "graspcell.quality/1"
VERIFY = "graspcell.verify/1"
DEPTH = "graspcell.depth/1"
SCHEMAS = (STATE, ATTEMPT, SUMMARY, REPLY, INFO)

REQUIRED: dict[str, tuple[str, ...]] = {
    STATE: ("state", "prev", "event", "attempt", "gripper", "policy"),
    ATTEMPT: ("attempt", "trial", "grasp", "success", "outcome", "t_c_s", "t_e_s", "gripper", "policy", "truth"),
    SUMMARY: ("trial", "attempts", "successes", "failures", "success_rate", "mean_t_c_s", "mean_t_e_s",
              "mpph", "objects_left", "done", "reason"),
    REPLY: ("ok", "error"),
    INFO: ("config", "versions", "schemas", "keys"),
}
ENVELOPE = ("schema", "cell", "seq", "t")
GRASP_FIELDS = ("u_px", "v_px", "angle_rad", "x_m", "y_m", "score")


class Sequencer:
    """`seq` per key: 1, 2, 3, ... for each key separately; thread-safe (replies come from callbacks)."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}
        self._lock = threading.Lock()

    def next(self, key: str) -> int:
        with self._lock:
            self._last[key] = self._last.get(key, 0) + 1
            return self._last[key]


def envelope(schema: str, cell: str, seq: int, t: float | None = None) -> dict[str, Any]:
    return {"schema": schema, "cell": cell, "seq": seq, "t": round(time.time() if t is None else t, 6)}


def state_message(cell: str, seq: int, *, state: str, prev: str | None, event: str | None,
                  attempt: int | None, gripper: str, policy: str, trial: int,
                  objects_left: int | None = None, pending: Mapping[str, Any] | None = None,
                  push: int | None = None, t: float | None = None) -> dict[str, Any]:
    """`pending`: requests taken but not yet applied (pause, stop, a gripper or policy swap); `push`:
    the push in flight or just ended (pushes are numbered apart from attempts), else null."""
    return {
        **envelope(STATE, cell, seq, t),
        "state": state, "prev": prev, "event": event, "attempt": attempt, "push": push,
        "gripper": gripper, "policy": policy, "trial": trial,
        "objects_left": objects_left, "pending": dict(pending or {}),
    }


def attempt_message(cell: str, seq: int, record: Mapping[str, Any], t: float | None = None) -> dict[str, Any]:
    """From a runner attempt record (controller/cycle/records.py); every record field is passed on."""
    return {**envelope(ATTEMPT, cell, seq, t), **_plain(record)}


def summary_message(cell: str, seq: int, summary: Mapping[str, Any], t: float | None = None) -> dict[str, Any]:
    return {**envelope(SUMMARY, cell, seq, t), **_plain(summary)}


def reply_message(cell: str, seq: int, *, ok: bool, error: str | None = None, t: float | None = None,
                  **returned: Any) -> dict[str, Any]:
    return {**envelope(REPLY, cell, seq, t), "ok": ok, "error": error, **_plain(returned)}


def info_message(cell: str, seq: int, *, config: Mapping[str, Any], versions: Mapping[str, str],
                 keys: Mapping[str, str], t: float | None = None, **extra: Any) -> dict[str, Any]:
    return {**envelope(INFO, cell, seq, t), "config": _plain(config), "versions": dict(versions),
            "schemas": list(SCHEMAS), "keys": dict(keys), **_plain(extra)}


def encode(message: Mapping[str, Any]) -> bytes:
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode("utf-8")


MAX_PAYLOAD_BYTES = 1 << 20   # a status message is a few hundred bytes; a reader refuses more than this
MAX_DEPTH = 32
MAX_NAME = 200                # cell ids, states, grippers, ...: names, not documents
MAX_INT = (1 << 63) - 1


def decode(payload: bytes | str) -> dict[str, Any]:
    """A message from its bytes; ValueError unless it is a JSON object with a string `schema` (NaN,
    Infinity and over-deep nesting included: ValueError, one reason)."""
    try:
        msg = json.loads(payload, parse_constant=_no_constant)
    except RecursionError:
        raise ValueError("nested too deep") from None
    if not isinstance(msg, dict) or not isinstance(msg.get("schema"), str):
        raise ValueError("not a graspcell message: expected a JSON object with a 'schema' field")
    return msg


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and -MAX_INT <= x <= MAX_INT


def _is_num(x: Any) -> bool:
    return (isinstance(x, float) and math.isfinite(x)) or _is_int(x)


def _is_name(x: Any) -> bool:
    return isinstance(x, str) and 0 < len(x) <= MAX_NAME


# per schema: field -> (test, what the contract allows); None allowed only where the test says so
_INT, _NUM, _NAME, _BOOL = (_is_int, "an integer"), (_is_num, "a finite number"), (_is_name, "a name"), \
    (lambda x: isinstance(x, bool), "true or false")


def _or_null(check: tuple) -> tuple:
    test, what = check
    return (lambda x: x is None or test(x)), f"{what} or null"


_POSITIVE_INT = (lambda x: _is_int(x) and x >= 0, "a non-negative integer")
_FIELDS: dict[str, dict[str, tuple]] = {
    STATE: {"state": _NAME, "prev": _or_null(_NAME), "event": _or_null(_NAME), "attempt": _or_null(_POSITIVE_INT),
            "push": _or_null(_POSITIVE_INT), "gripper": _NAME, "policy": _NAME, "trial": _or_null(_POSITIVE_INT), "objects_left": _or_null(_POSITIVE_INT),
            "pending": _or_null((lambda x: isinstance(x, dict), "an object"))},
    ATTEMPT: {"attempt": _POSITIVE_INT, "trial": _POSITIVE_INT, "success": _BOOL, "outcome": _NAME,
              "t_c_s": _or_null(_NUM), "t_e_s": _or_null(_NUM), "gripper": _NAME, "policy": _NAME,
              "grasp": _or_null((lambda x: isinstance(x, dict), "an object")),
              "push": _or_null((lambda x: isinstance(x, dict), "an object")), "kind": _or_null(_NAME)},
    SUMMARY: {"trial": _POSITIVE_INT, "attempts": _POSITIVE_INT, "successes": _POSITIVE_INT,
              "failures": _POSITIVE_INT, "success_rate": _or_null(_NUM), "mean_t_c_s": _or_null(_NUM),
              "mean_t_e_s": _or_null(_NUM), "mpph": _or_null(_NUM), "objects_left": _or_null(_POSITIVE_INT),
              "done": _BOOL, "reason": _or_null(_NAME), "pushes": _or_null(_POSITIVE_INT)},
}


def check_status(msg: Mapping[str, Any]) -> None:
    """ValueError (one reason) unless `msg` is what the contract allows on a status key: the envelope
    (`cell` a name, `seq` a positive integer, `t` a finite number), each known field of its schema of
    its type, and no NaN, infinity or nesting past MAX_DEPTH anywhere (unknown fields are kept, but
    must be plain JSON too). What every bus reader (watch, the dashboard's feed) runs before it keeps a
    message: a rogue peer's can then be dropped, never crash the reader."""
    if not _is_name(msg.get("cell")):
        raise ValueError("cell is not a name")
    if not (_is_int(msg.get("seq")) and msg["seq"] >= 1):
        raise ValueError(f"seq {msg.get('seq')!r:.40} is not a positive integer")
    if not _is_num(msg.get("t")):
        raise ValueError(f"t {msg.get('t')!r:.40} is not a finite number")
    for key, (test, what) in _FIELDS.get(msg.get("schema"), {}).items():
        if key in msg and not test(msg[key]):
            raise ValueError(f"{key} {msg[key]!r:.40} is not {what}")
    _plain_json(msg, 0)


def _plain_json(value: Any, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise ValueError(f"nested deeper than {MAX_DEPTH}")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("holds a number that is not finite")
    if isinstance(value, dict):
        for v in value.values():
            _plain_json(v, depth + 1)
    elif isinstance(value, list):
        for v in value:
            _plain_json(v, depth + 1)


def decode_plain(payload: bytes | str) -> dict[str, Any]:
    """A JSON object of plain, finite values (a picture's description); ValueError otherwise."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"larger than {MAX_PAYLOAD_BYTES >> 10} KiB")
    try:
        value = json.loads(payload, parse_constant=_no_constant)
    except RecursionError:
        raise ValueError("nested too deep") from None
    if not isinstance(value, dict):
        raise ValueError("not a JSON object")
    _plain_json(value, 0)
    return value


def decode_status(payload: bytes | str) -> dict[str, Any]:
    """decode + check_status, and a size bound: what a reader of `graspcell/*/status/**` keeps."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"larger than {MAX_PAYLOAD_BYTES >> 10} KiB")
    msg = decode(payload)
    check_status(msg)
    return msg


class DropLog:
    """One log line for a message a reader drops, then at most one a `every_s` with the count since:
    a flood of rogue messages is told, not echoed line by line."""

    def __init__(self, log, every_s: float = 5.0):
        self._log, self._every_s = log, every_s
        self._lock = threading.Lock()
        self._last = -every_s
        self._since = 0
        self.dropped = 0

    def drop(self, key: str, reason: str) -> None:
        with self._lock:
            self.dropped += 1
            self._since += 1
            now = time.monotonic()
            if now - self._last < self._every_s:
                return
            since, self._since, self._last = self._since, 0, now
        self._log.warning("a message the contract does not allow was dropped", key=key, reason=reason[:200],
                          dropped_since_last_line=since)

    def close(self) -> None:
        """The count dropped since the last line, told once at the end (when there is one to tell)."""
        with self._lock:
            since, self._since = self._since, 0
        if since:
            self._log.warning("messages the contract does not allow were dropped", dropped_since_last_line=since,
                              dropped_in_all=self.dropped)


def missing_fields(message: Mapping[str, Any]) -> list[str]:
    """Required fields of the message's schema that it lacks (what a reader that knows only docs/bus.md checks)."""
    need = ENVELOPE + REQUIRED.get(message.get("schema"), ())
    missing = [f for f in need if f not in message]
    if message.get("schema") == ATTEMPT and isinstance(message.get("grasp"), dict):
        missing += [f"grasp.{f}" for f in GRASP_FIELDS if f not in message["grasp"]]
    return missing


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, enums to their value, NaN/inf to None."""
    kind = type(value)
    if kind is str or kind is int or kind is bool or value is None:   # the common case, without ABC checks
        return value
    if kind is float:
        return value if math.isfinite(value) else None
    if kind is dict or isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):
        return _plain(value.tolist())
    if hasattr(value, "value"):
        return _plain(value.value)
    return str(value)
