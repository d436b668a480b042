"""Malformed bus commands for benchmarks/hostile.py: a seeded generator of payloads, each tagged with its
kind, and the classes a reply's error message falls into.

    for kind, payload in malformed(random.Random(0), 1000): ...

No payload here is a valid command: each one must be answered `ok: false` (an `ok: true` reply is a
finding). The kinds follow issue 13's probe: bad JSON, bad encoding, empty, wrong types, deep nesting,
duplicate keys, huge payloads, unknown commands, bad arguments.
"""

from __future__ import annotations

import json
import random
import re
from typing import Callable, Iterator

COMMANDS = ("pause", "resume", "stop", "reset", "gripper", "policy", "status")
_VALID = ('{"command": "status"}', '{"command": "gripper", "args": {"name": "omni2"}}',
          '{"command": "policy", "args": {"name": "heuristic"}}', '{"command": "stop", "args": {}}')
_WORDS = ("stop", "STOP", "Stop", "stop ", " stop", "st0p", "halt", "kill", "exit", "shutdown", "reboot",
          "status\x00", "stop\n", "ѕtop", "__class__", "eval", "exec", "rm -rf /", "", "null", "🤖")


def _bad_json(rng: random.Random) -> bytes:
    text = rng.choice(_VALID)
    variants: list[Callable[[], str]] = [
        lambda: text[: rng.randrange(1, len(text) - 1)],                        # cut short
        lambda: text.replace('"', "'"),                                          # single quotes
        lambda: text[:-1] + ",}",                                                 # trailing comma
        lambda: text + rng.choice(["}", "]", " x", ",", '{"a":1}']),            # trailing garbage
        lambda: text.replace(":", " ", 1),                                        # missing colon
        lambda: "{command: status}",
        lambda: '{"command": "status", "args": {"x": NaN, "y": -Infinity}',
        lambda: '{"command": "status" "args": {}}',
        lambda: "".join(rng.choice('{}[]":,ab01 \\') for _ in range(rng.randrange(1, 60))),
        lambda: '{"command": "st\\uZZZZ"}',
        lambda: '{"command": "status", "args": {"n": 1' + "0" * 5000 + "}}",   # past Python's int digit limit
    ]
    return rng.choice(variants)().encode("utf-8")


def _bad_encoding(rng: random.Random) -> bytes:
    text = rng.choice(_VALID).encode("utf-8")
    cut = rng.randrange(len(text))
    junk = rng.choice([b"\xff", b"\xfe\xff", b"\xc3\x28", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80",
                       bytes(rng.randrange(256) for _ in range(8))])
    if rng.random() < 0.3:
        return bytes(rng.randrange(128, 256) for _ in range(rng.randrange(1, 64)))
    return text[:cut] + junk + text[cut:]


def _empty(rng: random.Random) -> bytes | None:
    return rng.choice([None, b""])


def _wrong_types(rng: random.Random) -> bytes:
    command = rng.choice(COMMANDS)
    value = rng.choice([0, 1, -1, 3.5, True, None, [], ["stop"], {}, {"stop": 1}])
    body = rng.choice([
        lambda: rng.choice([[], ["stop"], "stop", 42, None, True, 1e308]),    # not an object
        lambda: {"command": value},                                             # command not a string
        lambda: {"command": command, "args": rng.choice([[], "x", 1, True, ["name", "rg6"]])},
        lambda: {"command": "gripper", "args": {"name": value}},
        lambda: {"command": "policy", "args": {"name": "heuristic", "model": value if value is not None else 7}},
        lambda: {"command": "policy", "args": {"name": value if value is not None else 0}},
        lambda: {"Command": command},
        lambda: {"args": {"name": "rg6"}},
    ])()
    return json.dumps(body).encode("utf-8")


def _deep(rng: random.Random) -> bytes:
    depth = rng.choice([17, 18, 50, 100, 1000, 3000, rng.randrange(17, 4000)])
    opener, closer = rng.choice([("[", "]"), ('{"a":', "}")])
    inner = opener * depth + "1" + closer * depth
    where = rng.choice(["top", "args", "value", "unclosed"])
    if where == "top":
        return inner.encode("utf-8")
    if where == "unclosed":
        return (opener * depth).encode("utf-8")
    if where == "args":
        return f'{{"command": "status", "args": {inner}}}'.encode("utf-8")
    return f'{{"command": "gripper", "args": {{"name": {inner}}}}}'.encode("utf-8")


def _duplicate_keys(rng: random.Random) -> bytes:
    a, b = rng.sample(COMMANDS, 2)
    return rng.choice([
        f'{{"command": "{a}", "command": "{b}"}}',
        f'{{"command": "{a}", "command": "{a}"}}',
        '{"command": "gripper", "args": {"name": "rg6", "name": "omni2"}}',
        f'{{"command": "{a}", "args": {{}}, "args": {{}}}}',
        '{"command": "status", "args": {"x": {"k": 1, "k": 2}}}',
    ]).encode("utf-8")


def _huge(rng: random.Random) -> bytes:
    size = rng.choice([8193, 9000, 65_536, 262_144, 1_048_576, rng.randrange(8193, 200_000)])
    pad = rng.choice(["a", " ", "\u00e9", "0"])
    filler = pad * (size // len(pad.encode("utf-8")) + 1)
    return rng.choice([
        lambda: json.dumps({"command": "status", "args": {"x": filler}}),
        lambda: json.dumps({"command": filler}),
        lambda: '{"command": "status"}' + " " * size,
        lambda: json.dumps({"command": "policy", "args": {"name": "heuristic", "model": filler}}),
    ])().encode("utf-8")


def _unknown_command(rng: random.Random) -> bytes:
    word = rng.choice(_WORDS) if rng.random() < 0.7 else "".join(
        chr(rng.randrange(32, 0x3000)) for _ in range(rng.randrange(1, 30)))
    if word in COMMANDS:
        word += "!"
    return json.dumps({"command": word, "args": {}}).encode("utf-8")


_OUTSIDE = ("/etc/passwd", "/proc/self/mem", "/etc/shadow", "/dev/zero", "../../../../etc/passwd",
            "models/../../../../etc/hostname", "/", "~/.ssh/id_rsa", "a\x00b", "x" * 5000, "", " ",
            "models/nonexistent.safetensors", "/tmp", "file:///etc/passwd")


def _bad_args(rng: random.Random) -> bytes:
    command = rng.choice(COMMANDS)
    body = rng.choice([
        lambda: {"command": command, "args": {rng.choice(["nam", "Name", "force", "x", "model"]) + "_": "1"}},
        lambda: {"command": rng.choice(["gripper", "policy"]), "args": {}},                       # missing name
        lambda: {"command": "gripper", "args": {"name": rng.choice(["rg7", "omni3", "", "RG6", "omni4 ",
                                                                      "../rg6", "scripted", "\u0000"])}},
        lambda: {"command": "policy", "args": {"name": rng.choice(["fcn2", "Heuristic", "", "torch", "../x",
                                                                     "os.system", "random "])}},
        lambda: {"command": "policy", "args": {"name": "heuristic", "model": rng.choice(_OUTSIDE)}},
        lambda: {"command": "stop", "args": {"reason": "because"}},
    ])()
    return json.dumps(body).encode("utf-8")


KINDS: dict[str, Callable[[random.Random], bytes | None]] = {
    "bad_json": _bad_json, "bad_encoding": _bad_encoding, "empty": _empty, "wrong_types": _wrong_types,
    "deep_nesting": _deep, "duplicate_keys": _duplicate_keys, "huge_payload": _huge,
    "unknown_command": _unknown_command, "bad_args": _bad_args,
}
_WEIGHTS = {"empty": 0.25}   # two payloads only: fewer of them


def malformed(rng: random.Random, n: int) -> Iterator[tuple[str, bytes | None]]:
    """`n` (kind, payload) pairs; the kinds in turns (weighted), each payload drawn from `rng`."""
    names = list(KINDS)
    weights = [_WEIGHTS.get(k, 1.0) for k in names]
    for _ in range(n):
        kind = rng.choices(names, weights)[0]
        yield kind, KINDS[kind](rng)


# ---------------------------------------------------------------- the replies

ERROR_CLASSES = (
    ("too_large", r"^payload too large"),
    ("too_deep", r"^payload nested deeper"),
    ("duplicate_key", r"^duplicate key"),
    ("not_utf8", r"^payload is not UTF-8"),
    ("not_json", r"^payload is not JSON"),
    ("empty", r"^empty payload"),
    ("not_object", r"^payload must be a JSON object"),
    ("command_not_string", r"^'command' must be a string"),
    ("unknown_command", r"^unknown command"),
    ("args_not_object", r"^'args' must be a JSON object"),
    ("unknown_argument", r"^\w+: unknown argument"),
    ("missing_argument", r"^\w+: missing argument"),
    ("argument_not_string", r"^\w+: argument '\w+' must be a string"),
    ("model_outside_dirs", r"^policy: model .* not found in the cell's model directories"),
    ("not_allowed_now", r"^\w+: not allowed now"),
    ("internal_error", r"internal error"),
    ("bad_gripper", r"(?i)^gripper|finger"),
    ("bad_policy", r"(?i)^policy"),
)


def error_class(message: str) -> str:
    for name, pattern in ERROR_CLASSES:
        if re.search(pattern, message):
            return name
    return "other"
