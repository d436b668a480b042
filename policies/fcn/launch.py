"""N processes of one run on this host, as torchrun would start them, and one line when one fails.

    run_processes(train_rank, (args,), nproc=2, echo=print)

Each process gets torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK, LOCAL_WORLD_SIZE) and calls
`entry(*args)`, which joins the group as under torchrun (policies/fcn/distributed.join_group). Only the
rendezvous differs: a file in a private temporary directory instead of torchrun's TCP store (which
listens on every interface), and gloo on the loopback interface, so nothing of a one-host run leaves
127.0.0.1. A process that fails records why (`fail`) before it exits; the first process to exit
non-zero stops the run: the others get a moment to record their own errors, then are terminated, and
the cause is raised here as one GraspcellError. The cause is, in this order: an error a process raised
itself (a damaged shard: the same BadInput class, exit 2), a process that died without a word (a
signal, a crash), and only then what the others saw of it (a closed gloo connection).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable

from adapters.core import errors
from adapters.core.errors import GraspcellError, RunFailure
from policies.fcn.distributed import RENDEZVOUS_FILE, lost_peer

GRACE_S = 3.0
"""After the first failure, how long the others have to record their own errors before they are stopped."""
STOP_S = 5.0
"""How long a terminated process has to exit before it is killed."""
_RECORDS = "GRASPCELL_RANK_RECORDS"


def loopback_interface() -> str | None:
    """The loopback interface's name (`lo` on Linux), for gloo's GLOO_SOCKET_IFNAME."""
    try:
        names = [name for _, name in socket.if_nameindex()]
    except OSError:  # pragma: no cover
        return None
    return next((n for n in names if n in ("lo", "lo0")), None)


def run_processes(entry: Callable[..., Any], args: tuple, nproc: int, echo: Callable[[str], None] = print) -> None:
    """Run `entry(*args)` in `nproc` fresh processes; return when all exited 0, raise the cause otherwise."""
    # fresh interpreters forked from one that has imported torch once (not N times, 5-10 s each here);
    # it has run no torch work, so forking it is safe, unlike forking this process
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["policies.fcn.train", "policies.fcn.distributed", "torch._dynamo"])
    with tempfile.TemporaryDirectory(prefix="graspcell-ranks-") as records:
        env = {"WORLD_SIZE": str(nproc), "LOCAL_WORLD_SIZE": str(nproc), _RECORDS: records,
               RENDEZVOUS_FILE: str(Path(records) / "rendezvous")}
        lo = loopback_interface()
        if lo and "GLOO_SOCKET_IFNAME" not in os.environ:
            env["GLOO_SOCKET_IFNAME"] = lo
        if lo and "NCCL_SOCKET_IFNAME" not in os.environ:   # nccl's bootstrap (--device cuda) too
            env["NCCL_SOCKET_IFNAME"] = lo
        # the launcher holds the only write end: when it dies, however, each process reads EOF and exits
        lifeline, held = ctx.Pipe(duplex=False)
        procs = [ctx.Process(target=_rank_main, name=f"graspcell-rank-{r}",
                             args=({**env, "RANK": str(r), "LOCAL_RANK": str(r)}, lifeline, entry, args))
                 for r in range(nproc)]
        try:
            try:
                for p in procs:
                    p.start()
                lifeline.close()
                echo(f"{nproc} processes on 127.0.0.1 (gloo), pids {', '.join(str(p.pid) for p in procs)}")
                died = _wait_for_first_failure(procs)
            except BaseException:
                _stop(procs)
                raise
            if died is None:
                return
            _wait(procs, GRACE_S)
            _stop(procs)
            raise _cause(procs, died, Path(records))
        finally:
            held.close()   # every process has exited by now


def _wait_for_first_failure(procs: list) -> tuple[int, int] | None:
    """(rank, exit code) of the first process to exit non-zero, or None when all exited 0."""
    alive = dict(enumerate(procs))
    while alive:
        ready = multiprocessing.connection.wait([p.sentinel for p in alive.values()])
        for rank, p in sorted(alive.items()):
            if p.sentinel in ready:
                p.join()
                del alive[rank]
                if p.exitcode != 0:
                    return rank, p.exitcode
    return None


def _wait(procs: list, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))


def _stop(procs: list) -> None:
    for p in procs:
        if p.is_alive():
            p.terminate()
    _wait(procs, STOP_S)
    for p in procs:
        if p.is_alive():
            p.kill()
            p.join()


def _how(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _cause(procs: list, died: tuple[int, int], records: Path) -> BaseException:
    n = len(procs)
    found = {}
    for path in records.glob("rank-*.json"):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            found[int(doc["rank"])] = doc
        except (OSError, ValueError, KeyError):
            continue   # a record cut short by the process's end: as if there were none
    by_time = sorted(found.values(), key=lambda d: d["time"])
    if any(d["kind"] == "interrupted" for d in by_time):
        return KeyboardInterrupt()
    own = [d for d in by_time if d["kind"] == "own"]
    if own:
        return _error(own[0]["class"], f"rank {own[0]['rank']} of {n}: {own[0]['message']}")
    rank, code = died
    if rank not in found:
        return RunFailure(f"rank {rank} of {n} died ({_how(code)}); the run is stopped, no model written")
    silent = [r for r, p in enumerate(procs) if r not in found and p.exitcode not in (0, None)
              and p.exitcode != -signal.SIGTERM]
    if silent:
        return RunFailure(f"rank {silent[0]} of {n} died ({_how(procs[silent[0]].exitcode)}); "
                          "the run is stopped, no model written")
    d = by_time[0]
    return RunFailure(f"rank {d['rank']} of {n}: {d['message']}; the run is stopped, no model written")


def _rank_main(env: dict[str, str], lifeline, entry: Callable[..., Any], args: tuple) -> None:
    """One process: torchrun's environment, then `entry`; any failure recorded, then exit non-zero."""
    os.environ.update(env)
    threading.Thread(target=_exit_with_launcher, args=(lifeline,), name="launcher-lifeline", daemon=True).start()
    try:
        entry(*args)
    except BaseException as exc:  # noqa: BLE001 - every way out is recorded for the launcher
        code = fail(exc)
        # out at once, not through sys.exit: the interpreter's way out joins the process's threads and
        # runs its finalizers, and one of them can wait on the group the peers are still in (a CI run
        # hung 100 s on a rank that had recorded its error); dying closes its connections, which is
        # what the peers need to fail at once
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os._exit(code)


def _classify(exc: BaseException) -> tuple[str, str, str, int]:
    """(kind, error class, one-line message, exit code) of a process's failure; kind is `own` (the
    process's own error), `peer` (it lost another process) or `interrupted`."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", "KeyboardInterrupt", "interrupted", 130
    if isinstance(exc, GraspcellError):
        return "own", type(exc).__name__, str(exc), exc.exit_code
    if isinstance(exc, SystemExit):
        code = exc.code if isinstance(exc.code, int) else 1
        return "own", "RunFailure", f"exited with code {code}", code or 1
    if lost_peer(exc):
        return "peer", "RunFailure", f"lost contact with the other processes ({_first_line(exc)})", 1
    return "own", "RunFailure", f"{type(exc).__name__}: {_first_line(exc)}", 1


def _error(cls_name: str, message: str) -> GraspcellError:
    cls = getattr(errors, cls_name, None)
    return (cls if isinstance(cls, type) and issubclass(cls, GraspcellError) else RunFailure)(message)


def one_line(exc: BaseException) -> BaseException:
    """`exc` of this process (under torchrun) as the one-line error the CLI prints, naming the rank."""
    kind, cls_name, message, _ = _classify(exc)
    if kind == "interrupted":
        return KeyboardInterrupt()
    return _error(cls_name, f"rank {os.environ.get('RANK', '?')} of {os.environ.get('WORLD_SIZE', '?')}: {message}")


def fail(exc: BaseException) -> int:
    """Record why this process fails, for the launcher that started it, and return its exit code."""
    kind, cls_name, message, code = _classify(exc)
    doc = {"rank": int(os.environ.get("RANK", 0)), "kind": kind, "class": cls_name, "message": message,
           "time": time.time(), "traceback": traceback.format_exc(limit=20)}
    tmp = Path(os.environ[_RECORDS]) / f".rank-{doc['rank']}.json"
    tmp.write_text(json.dumps(doc), encoding="utf-8")
    tmp.rename(tmp.with_name(tmp.name[1:]))   # whole or absent
    return code


def _first_line(exc: BaseException) -> str:
    text = (str(exc).strip().splitlines() or [""])[0]
    return text if len(text) <= 200 else text[:197] + "..."


def _exit_with_launcher(lifeline) -> None:
    """Exit when the launcher is gone (EOF on the pipe only it writes to), so that no process is left
    training alone: its parent is the fork server, which lives as long as its children do."""
    try:
        lifeline.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)
