"""A fleet worker: one cell that publishes each finished attempt, with its crop, to the collection's recorder.

    graspcell collect --preset 2Finger-RigidSoft-5K --worker 3 --set 'collect.connect=["tcp/10.0.0.5:7450"]'

It imports nothing of the dataset writer (no pyarrow): the recorder alone writes. Keys and payloads are
described in controller/jobs/collect_fleet.py and docs/collect.md.
"""

from __future__ import annotations

import base64
import json
import threading
import time
import uuid
from typing import Any

import structlog
import zenoh

from controller.config import Config, build_config
from adapters.core.errors import BadInput, BusError
from controller.jobs.collect import IdleGuard, cell_config, derive_seed, run_cell
from controller.listeners.recorder import DatasetRecorder

log = structlog.get_logger("graspcell.collect")

ATTEMPT_SCHEMA = "graspcell.dataset-attempt/1"
CONTROL_SCHEMA = "graspcell.dataset-control/1"
MATCH_WAIT_S = 30.0      # how long a worker waits for the recorder before giving up


def attempt_key(cell: str) -> str:
    return f"graspcell/{cell}/dataset/attempt"


def control_key(cell: str) -> str:
    return f"graspcell/{cell}/dataset/control"


def zenoh_config(listen: list[str], connect: list[str]) -> zenoh.Config:
    conf = zenoh.Config()
    for key, value in (("mode", "peer"), ("listen/endpoints", listen), ("connect/endpoints", connect),
                       ("scouting/multicast/enabled", False), ("scouting/gossip/enabled", False)):
        try:
            conf.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise BadInput(f"collect.{key.split('/')[0]}: zenoh refused {value!r}: {str(exc).splitlines()[0]}") from None
    return conf


def open_session(listen: list[str], connect: list[str]) -> zenoh.Session:
    try:
        return zenoh.open(zenoh_config(listen, connect))
    except zenoh.ZError as exc:
        raise BusError(f"collect: cannot open a zenoh session (listen {listen}, connect {connect}): "
                       f"{str(exc).splitlines()[0]}") from None


# ---------------------------------------------------------------- messages


def encode_attempt(*, cell: str, seq: int, dataset: str, worker: dict[str, Any], row: dict[str, Any],
                   frame: tuple[int, int]) -> bytes:
    body = dict(row, crop_png=base64.b64encode(row["crop_png"]).decode("ascii"))
    return json.dumps({"schema": ATTEMPT_SCHEMA, "cell": cell, "seq": seq, "t": time.time(), "dataset": dataset,
                       "worker": worker, "frame": {"width": frame[0], "height": frame[1]}, "row": body},
                      separators=(",", ":")).encode("utf-8")


def worker_process(raw: dict[str, Any], rank: int, restart: int, session: int, connect: list[str], dataset: str) -> None:
    """Entry point of a local worker process (spawned: nothing is inherited but these arguments)."""
    import sys

    from controller import logs

    logs.configure("json", "warning")
    cfg = build_config(raw, f"<collect worker {rank}>")
    try:
        run_worker(cfg, rank=rank, restart=restart, session=session, connect=connect, dataset=dataset)
    except Exception as exc:  # noqa: BLE001 - the recorder sees the exit code; the cause goes to stderr
        print(f"collect worker {rank}: {type(exc).__name__}: {exc}", file=sys.stderr)
        sys.exit(1)


def run_worker(cfg: Config, *, rank: int, restart: int = 0, session: int = 0, connect: list[str],
               dataset: str, install_signals: bool = True) -> None:
    """One cell publishing its attempts until the recorder says stop (or SIGINT/SIGTERM)."""
    seed = derive_seed(cfg.cell.seed, session, rank, restart)
    cell = f"{cfg.cell.id}-w{rank}"
    wcfg = cell_config(cfg, seed=seed, cell_id=cell)
    worker = {"rank": rank, "restart": restart, "session": session, "seed": seed, "run": uuid.uuid4().hex}
    runner_box: dict[str, Any] = {"runner": None, "stop": threading.Event()}

    def on_control(sample: zenoh.Sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if msg.get("schema") == CONTROL_SCHEMA and msg.get("dataset") == dataset and msg.get("command") == "stop":
            runner_box["stop"].set()
            if runner_box["runner"] is not None:
                runner_box["runner"].request("stop")

    with open_session([], connect) as zs:
        pub = zs.declare_publisher(attempt_key(cell), congestion_control=zenoh.CongestionControl.BLOCK,
                                   reliability=zenoh.Reliability.RELIABLE)
        sub = zs.declare_subscriber("graspcell/*/dataset/control", on_control)
        try:
            deadline = time.monotonic() + MATCH_WAIT_S
            # declarations propagate asynchronously: a put before the recorder matched would be lost
            while not pub.matching_status.matching:
                if time.monotonic() > deadline:
                    raise BusError(f"collect worker {rank}: no recorder subscribed within {MATCH_WAIT_S:g} s "
                                   f"(connect {connect})")
                time.sleep(0.01)
            seq = {"n": 0}

            def sink(row: dict[str, Any], observation) -> bool:
                seq["n"] += 1
                pub.put(encode_attempt(cell=cell, seq=seq["n"], dataset=dataset, worker=worker, row=row,
                                       frame=(observation.width, observation.height)))
                if not pub.matching_status.matching:
                    # the recorder is gone (killed, or its host unreachable): collecting on would be lost work
                    log.warning("recorder gone; worker stopping", rank=rank)
                    return False
                return not runner_box["stop"].is_set()

            def on_runner(runner) -> None:
                runner_box["runner"] = runner
                if runner_box["stop"].is_set():
                    runner.request("stop")

            recorder = DatasetRecorder(sink, cfg.collect.crop_px)
            run_cell(wcfg, [recorder, IdleGuard(cfg.collect.idle_trials)], install_signals, on_runner=on_runner)
        finally:
            sub.undeclare()
            pub.undeclare()
