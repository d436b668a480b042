"""Fleet collection: K cell processes publish their attempts over Zenoh to one recorder that writes the dataset.

    graspcell collect --preset 2Finger-RigidSoft-5K --out data/rs --workers 2

Keys (documented in docs/collect.md):
    graspcell/<cell>/dataset/attempt   one finished attempt with its crop   graspcell.dataset-attempt/1
    graspcell/<cell>/dataset/control   the recorder's `stop`                graspcell.dataset-control/1

The recorder listens on `[collect] listen` (port 0: a free port, told to its local workers); workers on
other hosts reach it with `[collect] connect`, directly or through a Zenoh router. Each worker process
has a run id, and numbers its messages (`seq`, from 1, in order); the recorder writes a message only
if its seq is past the last one written for that run, so nothing is written twice, and assigns the dataset's attempt ids itself. A local worker
that dies is reported and restarted with a new seed (rank, restart) and loses only its attempt in flight.
"""

from __future__ import annotations

import base64
import json
import multiprocessing
import queue
import socket
import threading
import time
from pathlib import Path
from typing import Any

import structlog
import zenoh

from controller.config import Config
from controller.dataset import COLUMNS
from controller.errors import RunFailure
from controller.jobs.collect import CollectProgress, _counts, open_writer
from controller.jobs.collect_worker import ATTEMPT_SCHEMA, CONTROL_SCHEMA, control_key, open_session, worker_process

log = structlog.get_logger("graspcell.collect")

ROW_FIELDS = tuple(c for c in COLUMNS if c != "attempt")
STOP_GRACE_S = 60.0      # how long the recorder waits for its workers to finish their attempt


def concrete(endpoint: str) -> str:
    """`tcp/HOST:0` with a free port in place of 0 (local workers must be told a real port)."""
    proto, _, rest = endpoint.partition("/")
    host, _, port = rest.rpartition(":")
    if proto != "tcp" or port != "0":
        return endpoint
    with socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET) as s:
        s.bind((host.strip("[]"), 0))
        return f"{proto}/{host}:{s.getsockname()[1]}"


def decode_attempt(payload: bytes) -> dict[str, Any]:
    """The message with `row` ready for the writer; ValueError when it is not a dataset attempt."""
    msg = json.loads(payload)
    if not isinstance(msg, dict) or msg.get("schema") != ATTEMPT_SCHEMA:
        raise ValueError(f"schema {msg.get('schema') if isinstance(msg, dict) else None!r}, expected {ATTEMPT_SCHEMA}")
    row = msg["row"]
    missing = [k for k in ROW_FIELDS if k not in row]
    if missing:
        raise ValueError(f"row lacks {', '.join(missing)}")
    msg["row"] = {k: row[k] for k in ROW_FIELDS}
    msg["row"]["crop_png"] = base64.b64decode(row["crop_png"])
    return msg


# ---------------------------------------------------------------- the recorder


class _Worker:
    def __init__(self, rank: int):
        self.rank = rank
        self.restarts = 0
        self.process: multiprocessing.Process | None = None


def collect_fleet(cfg: Config, out: str | Path, *, resume: bool = False, name: str | None = None,
                  install_signals: bool = True, show_progress: bool = True) -> dict[str, Any]:
    """Start `[collect] workers` local workers, write what every worker on the bus sends, stop them at the count."""
    c = cfg.collect
    target = c.attempts
    writer = open_writer(cfg, out, resume=resume, name=name)
    dataset = writer.info["name"]
    listen = [concrete(e) for e in c.listen]
    inbox: queue.Queue = queue.Queue(maxsize=256)
    closing = threading.Event()

    def on_attempt(sample: zenoh.Sample) -> None:
        item = sample.payload.to_bytes()
        while not closing.is_set():   # a full inbox blocks zenoh, and BLOCK congestion blocks the publishers
            try:
                inbox.put(item, timeout=0.2)
                return
            except queue.Full:
                continue

    ctx = multiprocessing.get_context("spawn")
    workers = [_Worker(rank) for rank in range(c.workers)]
    last_seq: dict[str, int] = {}   # worker run -> newest seq written (a publisher's messages arrive in order)
    stats = {"surplus": 0, "rejected": 0, "restarts": 0}
    stop_requested = threading.Event()
    try:
        session = writer.start_session(workers=c.workers, target=target, listen=listen, overrides=list(cfg.overrides))
        log.info("collect fleet", out=str(out), name=dataset, have=writer.attempts, target=target,
                 workers=c.workers, listen=listen, session=session, resolved=cfg.to_dict())
        raw = cfg.to_dict()

        def start(w: _Worker) -> None:
            w.process = ctx.Process(target=worker_process, name=f"collect-worker-{w.rank}", daemon=False,
                                    args=(raw, w.rank, w.restarts, session, listen + list(c.connect), dataset))
            w.process.start()

        restore = _stop_on_signals(stop_requested) if install_signals else None
        with open_session(listen, list(c.connect)) as zs, \
                CollectProgress(target, writer.attempts, writer.successes, show_progress) as progress:
            sub = zs.declare_subscriber("graspcell/*/dataset/attempt", on_attempt)
            control = zs.declare_publisher(control_key(cfg.cell.id), congestion_control=zenoh.CongestionControl.BLOCK,
                                           reliability=zenoh.Reliability.RELIABLE)
            try:
                if writer.attempts < target:
                    for w in workers:
                        start(w)

                def take(batch: list[bytes]) -> None:
                    rows = []
                    for payload in batch:
                        try:
                            msg = decode_attempt(payload)
                        except (ValueError, KeyError, TypeError) as exc:
                            stats["rejected"] += 1
                            log.warning("message ignored", error=str(exc))
                            continue
                        run = msg["worker"].get("run", "")
                        if msg.get("dataset") != dataset or msg["seq"] <= last_seq.get(run, 0):
                            continue
                        if run not in last_seq:
                            writer.add_seed(session=msg["worker"].get("session"), worker=msg["worker"].get("rank"),
                                            restart=msg["worker"].get("restart"), seed=msg["worker"].get("seed"),
                                            cell=msg["cell"])
                        last_seq[run] = msg["seq"]
                        writer.note_frame(msg["frame"]["width"], msg["frame"]["height"], msg["row"]["crop_px"])
                        rows.append(msg["row"])
                    room = max(0, target - writer.attempts)
                    stats["surplus"] += max(0, len(rows) - room)
                    rows = rows[:room]
                    if rows:
                        writer.append_many(rows)
                        for r in rows:
                            progress.advance(r["label"])

                while writer.attempts < target and not stop_requested.is_set():
                    batch = _drain(inbox, timeout_s=0.5)
                    if batch:
                        take(batch)
                    _supervise(workers, start, c.max_restarts, stats)
                # stop: the workers finish their attempt in flight; keep what they send up to the count
                control.put(json.dumps({"schema": CONTROL_SCHEMA, "cell": cfg.cell.id, "seq": 1, "t": time.time(),
                                        "dataset": dataset, "command": "stop"}).encode("utf-8"))
                deadline = time.monotonic() + STOP_GRACE_S
                while any(w.process is not None and w.process.is_alive() for w in workers):
                    if time.monotonic() > deadline:
                        for w in workers:
                            if w.process is not None and w.process.is_alive():
                                log.warning("worker did not stop; terminating", rank=w.rank)
                                w.process.terminate()
                        break
                    batch = _drain(inbox, timeout_s=0.2)
                    if batch:
                        take(batch)
                take(_drain(inbox, timeout_s=0.2))
            finally:
                closing.set()
                sub.undeclare()
                control.undeclare()
                if restore:
                    restore()
    finally:
        for w in workers:
            if w.process is not None:
                if w.process.is_alive():
                    w.process.terminate()
                w.process.join(timeout=10)
        writer.close()
    result = _counts(writer)
    result.update(stats)
    return result


def _drain(inbox: queue.Queue, timeout_s: float, most: int = 256) -> list[bytes]:
    """What the inbox holds (waiting up to `timeout_s` for the first), at most `most` messages."""
    try:
        batch = [inbox.get(timeout=timeout_s)]
    except queue.Empty:
        return []
    while len(batch) < most:
        try:
            batch.append(inbox.get_nowait())
        except queue.Empty:
            break
    return batch


def _supervise(workers: list[_Worker], start, max_restarts: int, stats: dict[str, int]) -> None:
    """Report a worker that exited and start it again (its attempt in flight is lost, nothing else)."""
    for w in workers:
        p = w.process
        if p is None or p.is_alive():
            continue
        p.join()
        code = p.exitcode
        cause = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        if w.restarts >= max_restarts:
            raise RunFailure(f"collect worker {w.rank} died ({cause}) after {w.restarts} restarts; "
                             "see its stderr above, or raise [collect] max_restarts")
        w.restarts += 1
        stats["restarts"] += 1
        log.warning("worker died; restarting", rank=w.rank, cause=cause, restart=w.restarts)
        start(w)


def _stop_on_signals(event: threading.Event):
    """SIGINT/SIGTERM: stop collecting; the workers finish their attempt in flight and the dataset is flushed."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, _frame):
        if event.is_set():
            raise KeyboardInterrupt
        log.info("stop requested", signal=signal.Signals(signum).name)
        event.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    return lambda: [signal.signal(s, h) for s, h in old.items()]
