"""`graspcell send CELL COMMAND [ARGS]`: one command to a running cell; prints its reply.

    graspcell send cell0 status
    graspcell send cell0 gripper '{"name": "omni2"}'       # or: gripper name=omni2
    graspcell send cell0 policy name=heuristic
    graspcell send cell0 info                              # the resolved config, versions, schema ids
    graspcell send cell1 stop --connect tcp/10.0.0.5:7447  # a cell reporting to a router elsewhere
    graspcell send cell0 stop --connect tls/10.0.0.5:7447 --tls-ca ca.pem --tls-cert operator.pem --tls-key operator.key

Exit 0 only when the reply says ok; 1 when it says no or no cell answered; 2 for bad arguments.
With --tls-cert and --tls-key every command is signed with them (controller/bus/signing.py): a cell with
`[bus] commanders` takes signed commands only.
"""

from __future__ import annotations

import json
import re
import time
from typing import TYPE_CHECKING, Any

from controller.cycle.commands import COMMANDS
from controller.config.compose import CELL_ID_PATTERN
from adapters.core.errors import BadInput, BusError, CommandError

if TYPE_CHECKING:  # pragma: no cover
    from controller.bus.signing import Signer


def parse_args(words: list[str]) -> dict[str, Any]:
    """ARGS as one JSON object, or as `key=value` words (values are strings)."""
    if not words:
        return {}
    if len(words) == 1 and words[0].lstrip().startswith("{"):
        try:
            args = json.loads(words[0])
        except json.JSONDecodeError as exc:
            raise CommandError(f"ARGS '{words[0]}': not JSON: {exc.msg}; e.g. '{{\"name\": \"omni2\"}}' or name=omni2") from None
        if not isinstance(args, dict):
            raise CommandError(f"ARGS '{words[0]}': must be a JSON object")
        return args
    args = {}
    for word in words:
        key, sep, value = word.partition("=")
        if not sep or not key:
            raise CommandError(f"ARGS '{word}': expected key=value or one JSON object, e.g. name=omni2")
        args[key] = value
    return args


def send(cell: str, command: str, args: dict[str, Any], *, connect: list[str], mode: str = "client",
         timeout_s: float = 5.0, tls=None) -> dict[str, Any]:
    """The cell's reply (a graspcell.reply/1 or, for `info`, graspcell.info/1 message); `tls` from
    `bus_security.client_tls`: with a client certificate, the command is signed with it."""
    from controller.bus.security import client_signer
    from controller.bus.session import BusSession, client_plan

    if not re.match(CELL_ID_PATTERN, cell):
        raise BadInput(f"CELL '{cell}': a cell id is letters, digits, '-' and '_'")
    if command not in COMMANDS and command != "info":
        raise CommandError(f"COMMAND '{command}': unknown; known: {', '.join(COMMANDS)}, info")
    # read before connecting, so a bad file is one line at once; it signs when the query goes out
    signer = client_signer(tls)
    with BusSession.open(client_plan(connect, mode, timeout_s, tls), name="send") as bus:
        return ask(bus.session, cell, command, args, timeout_s=timeout_s, where=", ".join(connect), signer=signer)


def ask(session, cell: str, command: str, args: dict[str, Any], *, timeout_s: float = 5.0,
        where: str = "the bus", signer: "Signer | None" = None) -> dict[str, Any]:
    """One command (or `info`) to `cell` over an open zenoh session; its reply, decoded. BusError when
    no cell answers. Also what the dashboard's buttons go through (controller/dashboard/feed.py).
    `signer` (signing.Signer) signs the command once the cell's queryable is matched, so `t` is fresh."""
    from controller.bus.session import keys

    key = keys.info(cell) if command == "info" else keys.cmd(cell)
    querier = session.declare_querier(key, timeout=timeout_s)
    try:
        # Declarations propagate asynchronously: a query sent before the cell's queryable is
        # known here gets no reply at all, so wait (bounded) for it to match.
        deadline = time.monotonic() + timeout_s
        while not querier.matching_status.matching:
            if time.monotonic() >= deadline:
                raise BusError(f"no cell '{cell}' on the bus at {where} within {timeout_s:g} s; "
                               "is `graspcell run` running (with [bus] enabled)?")
            time.sleep(0.005)
        payload = None
        if command != "info":
            request = {"command": command, "args": args}
            payload = json.dumps(signer.sign(request, cell) if signer is not None else request)
        for reply in querier.get(payload=payload):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string())
            raise BusError(f"cell '{cell}': {reply.err.payload.to_string()}")
    finally:
        querier.undeclare()
    # zenoh ends a query it drops by access control at once, with no reply at all (a timeout is an error reply)
    raise BusError(f"cell '{cell}' gave no reply: a cell with [bus] commanders drops the commands of every peer whose "
                   "certificate it does not list (--tls-cert, --tls-key of a listed one), or the cell just closed")
