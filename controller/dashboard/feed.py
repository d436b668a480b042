"""The dashboard's bus side: one client session, like `graspcell watch`'s, feeding a `Board`.

    feed = Feed(board, connect=["tcp/127.0.0.1:7447"])
    feed.start()                        # keeps trying until the bus answers; the page says so meanwhile
    feed.command("cell0", "pause", {})  # the cell's graspcell.reply/1
    feed.close()

It subscribes to every cell's status streams and pictures and to their liveliness tokens, and asks
the cells' caches for their last messages, so a dashboard started late shows each cell at once. The
cells do not know it exists. A cell that is not up yet is not an error: the feed retries every
second (a client session needs a peer to open), and the page shows that it waits.

What comes in is checked against the contract first (messages.decode_status; a picture's description
parsed the same way): a rogue peer's message is dropped with one log line (at most one every 5 s),
so nothing it sends can reach a page as NaN or break the board.
"""

from __future__ import annotations

import base64
import threading
from typing import Any

import structlog

from adapters.core.errors import BusError
from controller.bus import messages as msgs
from controller.bus.security import client_signer
from controller.dashboard.board import Board
from controller.jobs.watch import presence_message

log = structlog.get_logger("graspcell.dashboard")

RETRY_S = 1.0
_PICTURE_OF_KEY = {"rgb": msgs.FRAME, "quality": msgs.QUALITY, "depth": msgs.DEPTH, "verify": msgs.VERIFY}
MAX_PICTURE_BYTES = 8 << 20   # a 1280x720 frame is ~100 KB as JPEG; every page is sent each picture


class Feed:
    def __init__(self, board: Board, connect: list[str], mode: str = "client", command_timeout_s: float = 5.0,
                 tls=None):
        """`tls` (`bus_security.client_tls`): reach cells on tls/ endpoints; with a client certificate
        the page's commands are signed with it, as a cell with `[bus] commanders` requires."""
        self.board = board
        self.connect = list(connect)
        self.mode = mode
        self.command_timeout_s = command_timeout_s
        self.tls = tls
        # read before the session opens: a bad file is one line at start, not a failing button later
        self._signer = client_signer(tls)
        self._bus = None
        self._closing = threading.Event()
        self._opened = threading.Event()
        self._thread: threading.Thread | None = None
        self.drops = msgs.DropLog(log)

    # ------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._thread = threading.Thread(target=self._open_loop, name="dashboard-feed", daemon=True)
        self._thread.start()

    def wait_open(self, timeout_s: float) -> bool:
        return self._opened.wait(timeout_s)

    def close(self) -> None:
        self._closing.set()
        if self._thread is not None:
            self._thread.join(5.0)
        if self._bus is not None:
            self._bus.close()   # undeclares the subscribers: no hang at exit
        self.drops.close()

    def _open_loop(self) -> None:
        from controller.bus.session import BusSession, SessionPlan

        plan = SessionPlan(self.mode, [], self.connect, False, True, 1.0, tls=self.tls)
        said = None
        while not self._closing.is_set():
            try:
                bus = BusSession.open(plan, name="dashboard")
            except BusError as exc:
                if str(exc) != said:
                    said = str(exc)
                    log.warning("waiting for the bus", error=said)
                    self.board.set_bus("waiting", connect=self.connect, error=said)
                self._closing.wait(RETRY_S)
                continue
            if self._closing.is_set():
                bus.close()
                return
            self._bus = bus
            self._declare(bus)
            self.board.set_bus("connected", connect=self.connect)
            log.info("dashboard on the bus", connect=self.connect, mode=self.mode)
            self._opened.set()
            return

    def _declare(self, bus) -> None:
        from controller.bus.session import keys

        bus.subscriber(keys.status(), lambda s: self._status(s.payload.to_bytes(), str(s.key_expr)))
        bus.subscriber(keys.camera(), self._picture)
        bus.liveliness_subscriber(keys.alive(), lambda s: self.board.take(presence_message(s)))
        for reply in bus.session.get(keys.status(), timeout=2.0):   # the caches: each cell's last messages
            if reply.ok is not None:
                self._status(reply.ok.payload.to_bytes(), str(reply.ok.key_expr))

    # ------------------------------------------------------------ in (zenoh threads)
    def _status(self, payload: bytes, key: str = "") -> None:
        try:
            message = msgs.decode_status(payload)
        except (ValueError, UnicodeDecodeError) as exc:   # not what the contract allows: dropped, told once
            self.drops.drop(key, str(exc))
            return
        self.board.take(message)

    def _picture(self, sample) -> None:
        from controller.bus.session import keys

        key = str(sample.key_expr)
        schema = _PICTURE_OF_KEY.get(key.rsplit("/", 1)[-1])
        cell = keys.cell_of(key)
        if schema is None or cell is None:
            return
        if len(sample.payload) > MAX_PICTURE_BYTES:
            self.drops.drop(key, f"picture larger than {MAX_PICTURE_BYTES >> 20} MiB")
            return
        described: dict[str, Any] = {}
        if sample.attachment is not None:
            try:
                described = msgs.decode_plain(sample.attachment.to_bytes())
            except (ValueError, UnicodeDecodeError) as exc:
                self.drops.drop(key, f"picture description: {exc}")
                described = {}
        mime = str(sample.encoding).split(";")[0]
        if mime not in ("image/jpeg", "image/png"):
            mime = "image/jpeg" if schema in (msgs.FRAME, msgs.DEPTH) else "image/png"
        data = base64.b64encode(sample.payload.to_bytes()).decode("ascii")
        self.board.take({**described, "schema": schema, "cell": cell, "src": f"data:{mime};base64,{data}"})

    # ------------------------------------------------------------ out (the page's buttons)
    def command(self, cell: str, command: str, args: dict[str, Any]) -> dict[str, Any]:
        """The cell's reply; BusError when the bus is not up or the cell does not answer."""
        from controller.jobs.send import ask

        if self._bus is None:
            raise BusError(f"not connected to the bus yet ({', '.join(self.connect)})")
        return ask(self._bus.session, cell, command, args, timeout_s=self.command_timeout_s,
                   where=", ".join(self.connect), signer=self._signer)
