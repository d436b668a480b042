"""`graspcell learn`: the paper's interactive learning as one command, round after round.

    graspcell learn --rounds 3 --attempts-per-round 2000 --workers 2 --out runs/learn
    graspcell learn --rounds 3 --attempts-per-round 2000 --out runs/learn --resume     # after a kill
    graspcell learn --config config/cells/ur5_rg6_d435.toml --data data/mine ...       # a real cell

Round 0 starts from the datasets given (`--data DIR[:FRACTION]`) or, without them, collects
`--attempts-per-round` attempts with random grasps (the paper's first datasets). Each later round
collects with the best model so far, exploring around its map (`[cycle] top_k` best grasps weighed by
their scores, and a share `--explore-random` of attempts drawn from everything the map offers, so that
its own mistakes are sampled); every round then trains on all the data so far with the classes
balanced (`--class-weight balanced`: successes and failures weigh half the loss each), evaluates the
new model on a fixed selection set of clutter scenes (`--selection-seeds`, `--selection-trials`
trials of the config's `[task] attempts` each: scenes no collection used, collection seeds are
derived apart) and promotes it only when its success rate is higher than the best model's on that
set by a one-sided two-proportion z-test at 5% (the first model is promoted as the first best). The
heuristic and, where the world has ground truth, the `truth` ceiling run once on the same set.

Every step (collect, train, evaluate, promote) is recorded in `OUT/steps.json` as it finishes
(controller/jobs/steps.py): `--resume` continues a killed run without doing a step twice; a
collection cut short continues its dataset (collect --resume). `OUT/report.md`, `OUT/learning.png`
and `OUT/results.json` are rewritten at the end of every run. Layout: `data/round-K/`,
`models/round-K.{safetensors,json,curves.png}`, `eval/<step>/`, `configs/<step>.toml`.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import structlog

from adapters.base import SceneOracle
from adapters.core.errors import BadInput
from adapters.core.stats import two_proportion_z
from controller.config.compose import Config
from controller.jobs.eval_report import rates_of
from controller.jobs.steps import Step, StepLog
from controller.listeners.results import prepare_out_dir

log = structlog.get_logger("graspcell.learn")

STEPS_FILE = "steps.json"
Z_95_ONE_SIDED = 1.644854
# seconds per unit of work on this 2-core machine, for the ETA (refined from the steps run so far)
COST_S = {"collect": 0.35, "train": 1 / 250, "eval": 0.6, "promote": 0.0}
SELECTION_SEEDS = (2000, 2100, 2200, 2300, 2400, 2500, 2600, 2700)   # docs/results.md's selection set


def _option(default: Any, text: str, **kw: Any) -> Any:
    """A plan field with its command-line help: the CLI builds `graspcell learn`'s options from these."""
    if callable(default):
        return field(default_factory=default, metadata={"help": text, **kw})
    return field(default=default, metadata={"help": text, **kw})


@dataclass(frozen=True)
class LearnPlan:
    """What a learning run does; validated by `check()`, recorded in steps.json (a resumed run must
    be given the same). Each field is one option of `graspcell learn` (controller/cli/learn.py)."""

    rounds: int = _option(None, "guided rounds after round 0", required=True)
    attempts_per_round: int = _option(None, "attempts each round collects", required=True)
    workers: int = _option(0, "collection worker processes (0: in this process)")
    data: tuple[str, ...] = _option((), "round 0's datasets, DIR[:FRACTION] (repeatable; default: collect "
                                        "round 0 with random grasps)", metavar="DIR[:FRACTION]")
    selection_seeds: tuple[int, ...] = _option(SELECTION_SEEDS, "the selection set's scene seeds")
    selection_trials: int = _option(5, "clutter trials per selection seed")
    epochs: int = _option(30, "at most this many epochs per training (early stop)")
    patience: int = _option(6, "stop a training after this many epochs without a lower validation loss")
    architecture: str = _option("fast", "the network (fast, paper, tiny)", flag="arch")
    top_k: int = _option(5, "guided rounds: choose among the map's k best grasps, weighed by their scores")
    explore_random: float = _option(0.2, "guided rounds: the share of attempts drawn from everything the map offers")
    seed: int = _option(0, "training seed and the collections' base seed")
    threads: int = _option(lambda: min(2, os.cpu_count() or 1), "torch threads for training")

    def check(self) -> None:
        def at_least(name: str, value: int, low: int) -> None:
            if not isinstance(value, int) or value < low:
                raise BadInput(f"--{name.replace('_', '-')} {value}: must be an integer >= {low}")

        at_least("rounds", self.rounds, 1)
        at_least("attempts_per_round", self.attempts_per_round, 1)
        at_least("workers", self.workers, 0)
        at_least("selection_trials", self.selection_trials, 1)
        at_least("epochs", self.epochs, 1)
        at_least("patience", self.patience, 1)
        at_least("top_k", self.top_k, 1)
        at_least("seed", self.seed, 0)
        at_least("threads", self.threads, 1)
        if not self.selection_seeds or any(not isinstance(s, int) or s < 0 for s in self.selection_seeds):
            raise BadInput(f"--selection-seeds {' '.join(map(str, self.selection_seeds))}: integers >= 0, at least one")
        if len(set(self.selection_seeds)) != len(self.selection_seeds):
            raise BadInput("--selection-seeds: a seed is repeated")
        if not (isinstance(self.explore_random, float) and math.isfinite(self.explore_random)
                and 0.0 <= self.explore_random <= 1.0):
            raise BadInput(f"--explore-random {self.explore_random}: a share between 0 and 1")
        from policies.fcn.config import ARCHITECTURES

        if self.architecture not in ARCHITECTURES:
            raise BadInput(f"--arch {self.architecture}: allowed: {', '.join(ARCHITECTURES)}")
        from policies.fcn.data import parse_data_arg

        for spec in self.data:
            path, _ = parse_data_arg(spec)
            if not (path / "info.json").is_file():
                raise BadInput(f"--data {spec}: no dataset there (no info.json); collect one with graspcell collect")

    def identity(self) -> dict[str, Any]:
        """What a resumed run must share. Threads and workers may change between sessions, and so may
        --rounds: a round's steps do not depend on how many follow it, so a run whose curve still
        rises is resumed with more rounds (its finished rounds kept), and one cut short with fewer."""
        out = asdict(self)
        for key in ("threads", "workers", "rounds"):
            out.pop(key)
        return {"plan": json.loads(json.dumps(out))}


def one_sided_higher(k1: int, n1: int, k2: int, n2: int) -> tuple[bool, float | None]:
    """Whether rate 1 is higher than rate 2 at the 5% level (pooled two-proportion z-test, one-sided),
    and z (None when either count is 0 or both rates are 0 or 1)."""
    z = two_proportion_z(k1, n1, k2, n2)
    return (z is not None and z > Z_95_ONE_SIDED), z


class Learning:
    """The steps of one learning run, bound to its base config and output directory."""

    def __init__(self, cfg: Config, learn: LearnPlan, out: Path, *, progress: bool = True,
                 echo: Callable[[str], None] = print):
        self.cfg, self.plan, self.out, self.progress, self.echo = cfg, learn, out, progress, echo
        self.log = StepLog(out / STEPS_FILE, verb="learn", schema="graspcell.learn/1",
                           identity=learn.identity(), echo=echo)

    # ------------------------------------------------------------------ paths and configs
    def dataset(self, k: int) -> Path:
        return self.out / "data" / f"round-{k}"

    def model(self, k: int) -> Path:
        return self.out / "models" / f"round-{k}"

    def config(self, changes: dict[str, dict[str, Any]], step: str) -> Config:
        # grasps only: the loop learns and judges grasps (a push is no grasp label)
        policy = {"push": False, **changes.get("policy", {})}
        cfg = self.cfg.derive({"bus": {"enabled": False}, **changes, "policy": policy}, source=f"learn step {step}")
        path = self.out / "configs" / f"{step}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(cfg.to_toml(), encoding="utf-8")
        return cfg

    def best(self) -> int | None:
        """The round whose model is the best so far (promoted last), None before any."""
        best = None
        for k in range(self.plan.rounds + 1):
            done = self.log.done.get(f"promote-r{k}")
            if done and done["result"]["promoted"]:
                best = k
        return best

    def learned(self, k: int) -> dict[str, dict[str, Any]]:
        # one torch thread beside the physics; min_score off: every grasp is attempted, as collected
        return {"type": "fcn", "model": f"{self.model(k)}.safetensors", "threads": 1, "min_score": 0.0}

    # ------------------------------------------------------------------ the plan
    def steps(self) -> list[Step]:
        steps = [self._evaluate("baseline-heuristic", {"type": "heuristic"}),
                 self._evaluate("baseline-truth", {"type": "truth"})]
        for k in range(self.plan.rounds + 1):
            if k > 0 or not self.plan.data:
                steps.append(self._collect(k))
            steps += [self._train(k), self._evaluate(f"eval-r{k}", None, k), self._promote(k)]
        return steps

    def _collect(self, k: int) -> Step:
        from controller.jobs.collect import collect_job

        p = self.plan

        def run() -> dict[str, Any]:
            best = self.best()
            policy = {"type": "random"} if best is None else self.learned(best)
            cycle = {} if best is None else {"top_k": p.top_k, "explore_weighted": True, "explore_random": p.explore_random}
            cycle["consecutive_failures_limit"] = self.cfg.task.attempts   # failures do not end a scene
            cfg = self.config({"policy": policy, "cycle": cycle, "task": {"place": "back"},
                               "cell": {"seed": self.plan.seed * 1000 + k},
                               "collect": {"attempts": p.attempts_per_round, "workers": p.workers}},
                              f"collect-r{k}")
            out = self.dataset(k)
            counts = collect_job(cfg, out, resume=(out / "info.json").exists(), name=f"learn-round-{k}",
                                 install_signals=False, show_progress=self.progress)
            return {"round": k, "guide": None if best is None else f"round-{best}", "attempts": counts["attempts"],
                    "successes": counts["successes"], "path": str(out.relative_to(self.out))}

        return Step(f"collect-r{k}", "collect", p.attempts_per_round, run)

    def _data(self, k: int) -> list[str]:
        """Every dataset of rounds 0..k: the given ones, then those collected."""
        out = list(self.plan.data)
        for j in range(k + 1):
            if j > 0 or not self.plan.data:
                out.append(str(self.dataset(j)))
        return out

    def _train(self, k: int) -> Step:
        from controller.jobs.train import train_job

        p = self.plan
        work = p.attempts_per_round * (k + 1) * p.epochs

        def run() -> dict[str, Any]:
            self.model(k).parent.mkdir(parents=True, exist_ok=True)
            sidecar = train_job(self._data(k), self.model(k), epochs=p.epochs, seed=p.seed, architecture=p.architecture,
                                patience=p.patience, class_weight="balanced", threads=p.threads,
                                progress=self.progress, echo=lambda _line: None)
            return {"round": k, "data": self._data(k), "validation": sidecar.get("validation", {}),
                    "path": str(self.model(k).relative_to(self.out)) + ".safetensors"}

        return Step(f"train-r{k}", "train", work, run)

    def _evaluate(self, name: str, policy: dict[str, Any] | None, k: int | None = None) -> Step:
        from controller.cycle.cell import build_world
        from controller.jobs.eval import eval_clutter

        p = self.plan

        def run() -> dict[str, Any]:
            cfg = self.config({"policy": policy if policy is not None else self.learned(k),
                               "task": {"trials": p.selection_trials}}, name)
            if cfg.policy.needs_scene_truth and not isinstance(build_world(cfg), SceneOracle):
                return {"skipped": f"world.type '{cfg.world.type}' gives no ground truth"}
            doc = eval_clutter(cfg, out=self.out / "eval" / name, seeds=list(p.selection_seeds),
                               print_table=lambda _t: None)
            return {"policy": cfg.policy.type, "round": k, "totals": rates_of(doc["totals"])}

        return Step(name, "eval", p.selection_trials * self.cfg.task.attempts * len(p.selection_seeds), run)

    def _promote(self, k: int) -> Step:
        def run() -> dict[str, Any]:
            new = self.log.done[f"eval-r{k}"]["result"]["totals"]
            best = self.best()
            if best is None:
                return {"round": k, "promoted": True, "against": None, "z": None,
                        "rule": "the first model is the first best"}
            old = self.log.done[f"eval-r{best}"]["result"]["totals"]
            higher, z = one_sided_higher(new["successes"], new["attempts"], old["successes"], old["attempts"])
            return {"round": k, "promoted": higher, "against": best, "z": None if z is None else round(z, 3),
                    "rule": "higher success on the selection set, one-sided two-proportion z-test at 5%"}

        return Step(f"promote-r{k}", "promote", 0, run)

    def run(self) -> dict[str, Any]:
        return self.log.run(self.steps(), COST_S)


def learn(cfg: Config, plan: LearnPlan, out: str | Path, *, resume: bool = False, progress: bool = True,
          echo: Callable[[str], None] = print) -> Path:
    """Run (or continue) a learning run; returns its report's path."""
    from controller.jobs.learn_report import write_report

    plan.check()
    out_dir = prepare_out_dir(out)
    learning = Learning(cfg, plan, out_dir, progress=progress, echo=echo)
    learning.log.load(resume)
    learning.log.save()
    done = learning.run()
    report = write_report(out_dir, plan, done, best=learning.best())
    echo(f"wrote {report}")
    return report
