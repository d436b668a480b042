"""The dashboard's HTTP side: the standard library's threading HTTP server, on loopback by default.

    with serving(("127.0.0.1", 8080), connect=["tcp/127.0.0.1:7447"]) as server:
        print(server.url)           # the page; the feed keeps trying until the bus answers

Routes:
    GET  /                      the page (static/index.html); /static/app.js, /static/app.css
    GET  /api/events            server-sent events: every cell's replay, then each event as it comes
    GET  /api/machine           the pick cycle's states and transitions (the page draws the diagram)
    GET  /api/options           what the controls offer: commands, finger configurations, policy types
    GET  /api/cells             each cell's latest state and summary (for scripts)
    POST /api/cells/CELL/cmd    {"command": ..., "args": {...}} -> the cell's graspcell.reply/1

The command endpoint changes a robot's behaviour, so it is guarded against other web pages the same
browser may have open: it takes only `application/json` (a cross-site form cannot send that without
a CORS preflight, which this server never grants), refuses a foreign `Origin`, and every request must
name this server in `Host` (no DNS rebinding), unless the dashboard listens on every interface.
"""

from __future__ import annotations

import json
import queue
import re
import socket
import threading
from contextlib import contextmanager
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import structlog

from adapters.core.errors import BadInput, BusError, CommandError
from controller.cycle.commands import MAX_PAYLOAD_BYTES, parse_command
from controller.config.compose import CELL_ID_PATTERN
from controller.dashboard.board import Board

log = structlog.get_logger("graspcell.dashboard")

STATIC = Path(__file__).parent / "static"
FILES = {"/": ("index.html", "text/html; charset=utf-8"),
         "/static/app.js": ("app.js", "text/javascript; charset=utf-8"),
         "/static/app.css": ("app.css", "text/css; charset=utf-8")}
KEEPALIVE_S = 10.0
_CMD_PATH = re.compile(r"^/api/cells/([^/]+)/cmd$")


class DashboardServer(ThreadingHTTPServer):
    daemon_threads = True          # an open event stream never holds the process at exit
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], board: Board, feed):
        self.board = board
        self.feed = feed
        self.closing = threading.Event()
        if ":" in address[0]:
            self.address_family = socket.AF_INET6
        super().__init__(address, _Handler)
        host, port = self.server_address[:2]
        self.url = f"http://{_url_host(host)}:{port}/"
        self.hosts = _allowed_hosts(address[0], port)

    def shutdown(self) -> None:
        self.closing.set()   # ends the event streams at their next wake-up
        super().shutdown()

    def handle_error(self, request, client_address) -> None:
        """A client that went away (reset, broken pipe, timed out) is one debug line, not the standard
        library's traceback on stderr; anything else one warning line."""
        import sys

        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            log.debug("client went away", client=client_address[0], error=type(exc).__name__)
        else:
            log.warning("request failed", client=client_address[0], error=f"{type(exc).__name__}: {exc}"[:200])


@contextmanager
def serving(address: tuple[str, int], connect: list[str], mode: str = "client", command_timeout_s: float = 5.0,
            tls=None):
    """The dashboard running: its feed on the bus and its HTTP server on a thread each; everything
    closed on exit. BadInput when `address` cannot be listened on. `command_timeout_s`: how long a
    button waits for its cell; `tls`: the feed's (Feed)."""
    from controller.dashboard.feed import Feed

    board = Board()
    feed = Feed(board, connect, mode=mode, command_timeout_s=command_timeout_s, tls=tls)
    try:
        server = DashboardServer(address, board, feed)
    except OSError as exc:
        raise BadInput(f"--listen {address[0]}:{address[1]}: cannot listen there: {exc.strerror or exc}; pick "
                       "another HOST:PORT (port 0: any free one)") from None
    feed.start()
    thread = threading.Thread(target=server.serve_forever, name="dashboard-http", daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.shutdown()
        server.server_close()
        feed.close()


class _Handler(BaseHTTPRequestHandler):
    server: DashboardServer
    protocol_version = "HTTP/1.1"

    # ------------------------------------------------------------ routes
    def do_GET(self) -> None:  # noqa: N802 - the standard library's name
        if not self._host_ok():
            return
        path = self.path.split("?", 1)[0]
        if path in FILES:
            name, ctype = FILES[path]
            self._send(HTTPStatus.OK, (STATIC / name).read_bytes(), ctype)
        elif path == "/api/events":
            self._events()
        elif path == "/api/machine":
            self._json(HTTPStatus.OK, machine_description())
        elif path == "/api/options":
            self._json(HTTPStatus.OK, control_options())
        elif path == "/api/cells":
            self._json(HTTPStatus.OK, self.server.board.snapshot())
        elif path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
        else:
            self._json(HTTPStatus.NOT_FOUND, {"ok": False, "error": f"no such page: {path[:80]}"})

    def do_POST(self) -> None:  # noqa: N802
        if not self._host_ok():
            return
        match = _CMD_PATH.match(self.path)
        if not match:
            self._json(HTTPStatus.NOT_FOUND, {"ok": False, "error": "POST only to /api/cells/CELL/cmd"})
            return
        status, body = self._command(unquote(match.group(1)))   # the page encodes the cell id
        self._json(status, body)

    # ------------------------------------------------------------ commands
    def _command(self, cell: str) -> tuple[HTTPStatus, dict[str, Any]]:
        origin = self.headers.get("Origin")
        # listening on every interface, any Host is taken; the Origin must still be the Host's own page
        allowed = self.server.hosts or {self.headers.get("Host") or ""}
        if origin is not None and origin.removeprefix("http://") not in allowed:
            return HTTPStatus.FORBIDDEN, {"ok": False, "error": f"Origin {origin[:80]}: commands come only from this dashboard's page"}
        if (self.headers.get("Content-Type") or "").split(";")[0].strip() != "application/json":
            return HTTPStatus.UNSUPPORTED_MEDIA_TYPE, {"ok": False, "error": "Content-Type must be application/json"}
        try:
            length = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            length = -1
        if not 0 < length <= MAX_PAYLOAD_BYTES:
            return HTTPStatus.BAD_REQUEST, {"ok": False, "error": f"a command is 1 to {MAX_PAYLOAD_BYTES} bytes of JSON"}
        payload = self.rfile.read(length)
        if not re.fullmatch(CELL_ID_PATTERN, cell):
            return HTTPStatus.BAD_REQUEST, {"ok": False, "error": f"cell '{cell[:40]}': a cell id is letters, digits, '-' and '_'"}
        try:
            request = parse_command(payload)   # the cell checks again; this gives the page the same words at once
        except CommandError as exc:
            return HTTPStatus.BAD_REQUEST, {"ok": False, "error": str(exc)}
        try:
            reply = self.server.feed.command(cell, request.kind, request.args)
        except BusError as exc:
            return HTTPStatus.GATEWAY_TIMEOUT, {"ok": False, "error": str(exc)}
        log.info("command sent", cell=cell, command=request.kind, ok=reply.get("ok"))
        return HTTPStatus.OK, reply

    # ------------------------------------------------------------ the event stream
    def _events(self) -> None:
        board = self.server.board
        q = board.subscribe()
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        self.close_connection = True
        try:
            while not self.server.closing.is_set():
                try:
                    event = q.get(timeout=KEEPALIVE_S)
                except queue.Empty:
                    self.wfile.write(b": keep-alive\n\n")   # also how a closed page is noticed
                    self.wfile.flush()
                    continue
                chunk = [event]
                while len(chunk) < 50:   # what else is waiting goes out in the same write
                    try:
                        chunk.append(q.get_nowait())
                    except queue.Empty:
                        break
                self.wfile.write(b"".join(_sse(e) for e in chunk))
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, OSError):
            pass   # the page went away
        finally:
            board.unsubscribe(q)

    # ------------------------------------------------------------ plumbing
    def _host_ok(self) -> bool:
        hosts = self.server.hosts
        if hosts is None or (self.headers.get("Host") or "") in hosts:
            return True
        self._json(HTTPStatus.MISDIRECTED_REQUEST, {"ok": False, "error": "unknown Host; open the address the dashboard printed"})
        return False

    def _json(self, status: HTTPStatus, body: dict[str, Any]) -> None:
        self._send(status, _encode(body), "application/json")

    def _send(self, status: HTTPStatus, data: bytes, ctype: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the standard library's name
        log.debug("http", request=format % args)


def machine_description() -> dict[str, Any]:
    """The pick cycle as declared (controller/cycle/machine.py): states, transitions, safe points."""
    from controller.jobs.diagram import transitions
    from controller.cycle.machine import PickCycle

    return {"states": [s.id for s in PickCycle.states], "initial": PickCycle.initial_state.id,
            "safe_points": sorted(PickCycle.SAFE_POINTS),
            "transitions": [[s, t, e] for s, t, e, _ in transitions() if s != t]}


def control_options() -> dict[str, Any]:
    from adapters.core.profiles import finger_configs
    from controller.config import registry
    from controller.cycle.commands import COMMANDS

    return {"commands": list(COMMANDS), "grippers": list(finger_configs()),
            "policies": [p for p in registry.policies.names() if p != "scripted"] + ["scripted"]}


def _encode(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _sse(event: dict[str, Any]) -> bytes:
    try:
        return b"data: " + _encode(event) + b"\n\n"
    except ValueError:   # NaN from a foreign publisher: the page's JSON.parse would refuse it
        return b""


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _allowed_hosts(host: str, port: int) -> set[str] | None:
    """The `Host` headers a request may carry; None (any) when listening on every interface."""
    if host in ("0.0.0.0", "::", ""):
        return None
    names = {_url_host(host)}
    if host in ("127.0.0.1", "localhost", "::1"):
        names |= {"127.0.0.1", "localhost", "[::1]"}
    return {f"{n}:{port}" for n in names}
