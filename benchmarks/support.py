"""What the benchmarks share: the repository root, a free loopback port, a config for the simulated
cell. Each benchmark runs as `.venv/bin/python benchmarks/NAME.py` (the project is installed in the
venv; this directory is the script's own, so `import support` finds this module)."""

from __future__ import annotations

import argparse
import json
import socket
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.config.compose import Config, build_config

if TYPE_CHECKING:  # pragma: no cover
    from controller.jobs.session import CellSession

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_json(path: Path | str, doc: Any, *, indent: int = 2, default=None) -> Path:
    """Write a benchmark's JSON result (UTF-8, a newline at the end), making its folder first."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=indent, default=default) + "\n", encoding="utf-8")
    return path


def sim_config(gripper: str = "rg6", objects: str = "ycb_l1", policy_type: str = "scripted",
               **sections: dict[str, Any]) -> Config:
    """A resolved config for the pybullet cell without the default file: 640x360 camera, no bus."""
    raw: dict[str, Any] = {
        "world": {"type": "pybullet"},
        "gripper": {"type": gripper},
        "policy": {"type": policy_type},
        "camera": {"width": 640, "height": 360},
        "task": {"objects": objects},
        "bus": {"enabled": False},
    }
    for name, body in sections.items():
        raw.setdefault(name, {}).update(body)
    return build_config(raw, "<sim_config>")


def collection_cycle(attempts: int) -> dict[str, Any]:
    """[cycle] for a pile that keeps its objects `attempts` attempts long (collection mode): no early end
    for failures in a row, and no failure memory (the paper's code had none; random grasps never repeat)."""
    return {"consecutive_failures_limit": attempts, "failure_memory_px": 0.0, "failure_memory_angle_deg": 0.0}


def drive(cfg: Config, *, trials: int = 1, listeners: list | None = None) -> "CellSession":
    """One run of `cfg`'s cell through the session `graspcell run` uses (the cycle, its outcome rule,
    its label): `trials` trials from scene seed `[cell] seed`, off the bus, no signal handlers. The
    closed session is returned: its scoreboard holds the attempt records and trial summaries."""
    from controller.jobs.session import CellSession

    with CellSession(cfg, listeners=listeners, signals=False, bus=False, log_attempts=False) as session:
        session.run(trials=trials)
    return session


def records_of(session) -> list[dict[str, Any]]:
    """The attempt records of a driven session, plus one `no_grasp` record for each trial that ended
    with no grasp left before its budget (what a hand-written loop counted as a failed attempt)."""
    board = session.scoreboard
    out = list(board.records)
    out += [{"outcome": "no_grasp", "success": False, "truth": None, "scene_seed": s.get("scene_seed")}
            for s in board.summaries if s["reason"] == "no_grasp"]
    return out


def scene_trial_args(doc: str, out_default: str, policy: str = "fcn", seeds=(2000, 2100, 2200, 2300),
                     trials: int = 5) -> argparse.Namespace:
    """The command line of a benchmark that runs `scene_trials`: --policy, --seeds, --trials, --set
    (config overrides, repeatable) and --out (default `out_default`, a path under benchmarks/results
    that may name {policy} and {seed}, the first seed); `doc` is the script's docstring."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--policy", default=policy)
    ap.add_argument("--seeds", type=int, nargs="+", default=list(seeds))
    ap.add_argument("--trials", type=int, default=trials, help="scene seeds seed .. seed + trials - 1 each")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", help=f"the JSON to write (default: benchmarks/results/{out_default})")
    args = ap.parse_args()
    args.out = Path(args.out) if args.out else RESULTS / out_default.format(policy=args.policy, seed=args.seeds[0])
    return args


def scene_trials(policy: str, seeds: list[int], trials: int, overrides: list[str]):
    """One trial of `policy` on each scene seed `seed + k` (k < `trials`, for each of `seeds`), a cell
    of its own each, off the bus: yields (scene seed, cell, runner) after the trial, with the cell
    still open (its world holds what the trial left); prints progress with rate and ETA after each."""
    from controller.config.compose import load_config
    from controller.cycle.cell import Cell
    from controller.cycle.runner import Runner

    start, n, done = time.perf_counter(), len(seeds) * trials, 0
    for seed in seeds:
        for k in range(trials):
            cfg = load_config(None, [f"policy.type={policy}", f"cell.seed={seed + k}", "bus.enabled=false", *overrides])
            with Cell(cfg) as cell:
                runner = Runner(cell)
                runner.run(trials=1)
                yield seed + k, cell, runner
            done += 1
            rate = done / (time.perf_counter() - start)
            print(f"[{done}/{n}, {rate * 60:.1f} trials/min, ETA {(n - done) / rate:.0f} s]", flush=True)
