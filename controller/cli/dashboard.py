"""`graspcell dashboard`: the cells on the bus, live in a browser (docs/dashboard.md).

    graspcell dashboard                                   # http://127.0.0.1:8080/, cells via the local hub
    graspcell dashboard --listen 127.0.0.1:0              # any free port (printed)
    graspcell dashboard --connect tcp/10.0.0.5:7447       # cells reporting to a router elsewhere
    graspcell dashboard --connect tls/10.0.0.5:7448 --tls-ca ca.pem --tls-cert shift-lead.pem --tls-key shift-lead.key
                                                          # a cell on TLS; its buttons sign with that certificate

A bus client only: it subscribes and queries like `graspcell watch` and `send`; the cells do not know
it exists. Ctrl-C or SIGTERM ends it (exit 0): the server and the bus session are closed first.
"""

from __future__ import annotations

import argparse
import queue
import re
import signal
import sys
import threading

DEFAULT_LISTEN = "127.0.0.1:8080"


def add_parser(sub, bus_options) -> None:
    d = sub.add_parser("dashboard", help="a live web page of every cell on the bus")
    d.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"where the page is served (default: {DEFAULT_LISTEN}, loopback only; port 0: any free port)")
    d.add_argument("--for", dest="duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    bus_options(d)


def parse_listen(text: str) -> tuple[str, int]:
    """HOST:PORT (IPv6 in brackets) -> (host, port); BadInput naming what is allowed."""
    from adapters.core.errors import BadInput

    m = re.fullmatch(r"\[([0-9A-Fa-f:.]+)\]:(\d{1,5})|([A-Za-z0-9.-]+):(\d{1,5})", text.strip())
    if not m:
        raise BadInput(f"--listen '{text[:60]}': expected HOST:PORT, e.g. 127.0.0.1:8080")
    host, port = (m.group(1), m.group(2)) if m.group(1) else (m.group(3), m.group(4))
    if int(port) > 65535:
        raise BadInput(f"--listen '{text[:60]}': port {port} is past 65535")
    return host, int(port)


def run(args: argparse.Namespace, connect: list[str], out=None) -> int:
    """Serve until Ctrl-C or `--for`; prints the page's address first."""
    from adapters.core.errors import BadInput
    from controller.bus.security import client_tls
    from controller.dashboard.server import serving

    out = out or sys.stdout
    if args.duration is not None and args.duration <= 0:
        raise BadInput(f"--for {args.duration}: must be positive")
    address = parse_listen(args.listen)
    tls = client_tls(connect, args.tls_ca, args.tls_cert, args.tls_key)
    with serving(address, connect, mode=args.mode, tls=tls) as server:
        if address[0] not in ("127.0.0.1", "localhost", "::1"):
            print(f"graspcell dashboard: listening on {args.listen}, beyond loopback: anyone who reaches it can "
                  "pause and stop the cells", file=sys.stderr)
        print(f"graspcell dashboard: {server.url}  (cells via {', '.join(connect)})", file=out, flush=True)
        done: queue.SimpleQueue = queue.SimpleQueue()
        old = _on_signals(done) if threading.current_thread() is threading.main_thread() else None
        try:
            done.get(timeout=args.duration)
        except (queue.Empty, KeyboardInterrupt):
            pass
        finally:
            if old:
                for signum, handler in old.items():
                    signal.signal(signum, handler)
    return 0


def _on_signals(done: queue.SimpleQueue) -> dict:
    """SIGINT and SIGTERM end the wait (a clean shutdown, exit 0) instead of killing the process (143).
    The handler only puts (a SimpleQueue's `put` takes no lock a signal could find held; an Event's
    `set` does: controller/cycle/signals.py)."""
    return {s: signal.signal(s, lambda n, _f: done.put(n)) for s in (signal.SIGINT, signal.SIGTERM)}
