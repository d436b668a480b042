"""`graspcell reproduce`: the paper's whole programme from one command, resumable at every step.

    graspcell reproduce --scale quick --out runs/reproduce
    graspcell reproduce --scale paper --out runs/reproduce-paper --resume

Each step (collect a dataset, train a model, run one test) is the ordinary verb's job with the
step's config; the plan is controller/experiments/reproduce_plan.py. `OUT/steps.json` records every finished
step with its result, rewritten after each one, so a killed run continues with `--resume` where it
stopped: finished steps are skipped, a collection picks up its dataset where it stopped (collect
--resume), a training or a test that was cut short is run again from its start. The report
(`report.md`, PNG plots, `results.json`) is written from `steps.json` at the end of every run.

Layout of OUT: `data/<dataset>/` (the five datasets of Table I), `models/<name>.{safetensors,json}`,
`eval/single/<test>/`, `eval/clutter/<row>/` (each an eval verb's results.json, results.md and plot),
`configs/<step>.toml` (the resolved config each step ran), `steps.json`, `report.md`, `results.json`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

import structlog

from adapters.base import SceneOracle
from adapters.core.errors import BadInput
from controller.config.compose import Config, load_config
from controller.experiments import reproduce_plan as plan
from controller.jobs.eval_report import rates_of
from controller.jobs.steps import Step, StepLog
from controller.listeners.results import prepare_out_dir

log = structlog.get_logger("graspcell.reproduce")

STEPS_FILE = "steps.json"
# seconds per unit of work on this 2-core machine, for the ETA (refined from the steps run so far)
COST_S = {"collect": 0.35, "train": 1 / 250, "single": 0.45, "clutter": 0.6}


class Programme:
    """The steps of one scale, bound to one output directory."""

    def __init__(self, scale: plan.Scale, out: Path, *, progress: bool = True,
                 echo: Callable[[str], None] = print):
        self.scale, self.out, self.progress, self.echo = scale, out, progress, echo
        self.log = StepLog(out / STEPS_FILE, verb="reproduce", schema="graspcell.reproduce/1",
                           identity={"scale": scale.name}, echo=echo)

    @property
    def done(self) -> dict[str, Any]:
        return self.log.done

    # ------------------------------------------------------------------ paths
    def dataset_dir(self, name: str) -> Path:
        return self.out / "data" / name

    def model_path(self, name: str) -> Path:
        return self.out / "models" / name

    # ------------------------------------------------------------------ configs
    def config(self, base: str | Path | None, overrides: list[str], step: str) -> Config:
        extra = [f"{k}={v}" for k, v in self.scale.extra.items()]
        cfg = load_config(base, ["bus.enabled=false", *extra, *overrides])
        path = self.out / "configs" / f"{step}.toml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(cfg.to_toml(), encoding="utf-8")
        return cfg

    def policy_sets(self, policy: str, model: str | None, sets: tuple[str, ...] = ()) -> list[str]:
        out = [f"policy.type={policy}", "policy.push=false"]   # the paper's cell had no push
        if model:
            # one torch thread: the physics of the same process needs the other core (OpenMP threads spin);
            # min_score off: the paper's protocol attempts the best grasp whatever its score (the shipped
            # config's even-odds bar would end a weak model's tests, and guided collection, unattempted)
            # fit_check and centre_grasps off too: the paper's policies offered every grasp their map scored,
            # where the map put it
            out += [f"policy.model={self.model_path(model)}.safetensors", "policy.threads=1", "policy.min_score=0",
                    "policy.fit_check=false", "policy.centre_grasps=false"]
        return out + [f"policy.{s}" for s in sets]

    # ------------------------------------------------------------------ the plan
    def steps(self) -> list[Step]:
        s = self.scale
        steps = [self._collect(name) for name in (plan.RIGID_RIGID, plan.RIGID_SOFT, plan.SOFT_RIGID_4)]
        steps.append(self._train(plan.GUIDE_MODEL, plan.MODELS[plan.GUIDE_MODEL]))
        steps += [self._collect(name, guide=plan.GUIDE_MODEL) for name in plan.GUIDED]
        steps += [self._train(name, mix) for name, mix in plan.MODELS.items() if name != plan.GUIDE_MODEL]
        steps += [self._train(f"size-{n}", s.size_mix(n)) for n in s.sizes]
        steps += [self._single(t) for t in plan.SINGLE_TESTS]
        steps += [self._single(plan.SingleTest(f"size-{n}", "fcn", "omni4", f"size-{n}")) for n in s.sizes]
        steps += [self._clutter(row) for row in plan.CLUTTER_ROWS]
        return steps

    def _collect(self, name: str, guide: str | None = None) -> Step:
        from controller.jobs.collect import collect_job, preset_path

        attempts = self.scale.attempts[name]

        def run() -> dict[str, Any]:
            sets = [f"collect.attempts={attempts}", "collect.workers=0"]
            if guide:
                sets += self.policy_sets("fcn", guide)
            cfg = self.config(preset_path(name), sets, f"collect-{name}")
            out = self.dataset_dir(name)
            resume = (out / "info.json").exists()
            counts = collect_job(cfg, out, resume=resume, name=name, install_signals=False,
                                 show_progress=self.progress)
            return {"dataset": name, "attempts": counts["attempts"], "successes": counts["successes"],
                    "guide": guide, "path": str(out.relative_to(self.out))}

        return Step(f"collect-{name}", "collect", attempts, run)

    def _train(self, name: str, mix: tuple[tuple[str, float], ...]) -> Step:
        from controller.jobs.train import train_job

        s = self.scale
        samples = sum(s.attempts[d] * f for d, f in mix)

        def run() -> dict[str, Any]:
            data = [f"{self.dataset_dir(d)}:{f:.6g}" for d, f in mix]
            self.model_path(name).parent.mkdir(parents=True, exist_ok=True)
            sidecar = train_job(data, self.model_path(name), epochs=s.epochs, seed=s.train_seed,
                                architecture=s.architecture, threads=min(2, os.cpu_count() or 1),
                                progress=self.progress, echo=lambda _line: None)
            return {"model": name, "mix": [[d, f] for d, f in mix], "attempts": round(samples),
                    "validation": sidecar.get("validation", {}),
                    "path": str(self.model_path(name).relative_to(self.out)) + ".safetensors"}

        return Step(f"train-{name}", "train", samples * s.epochs, run)

    def _single(self, test: plan.SingleTest) -> Step:
        from controller.jobs.eval import eval_single
        from controller.jobs.progress import eval_progress

        s = self.scale

        def run() -> dict[str, Any]:
            sets = [f"gripper.type={test.gripper}", f"task.objects={s.objects}", f"task.attempts={s.per_object}",
                    *self.policy_sets(test.policy, test.model, test.sets), *(f"cycle.{c}" for c in test.cycle)]
            cfg = self.config(None, sets, f"single-{test.name}")
            with eval_progress(cfg, "single", list(s.single_seeds), enabled=self.progress) as bar:
                doc = eval_single(cfg, out=self.out / "eval" / "single" / test.name, seeds=list(s.single_seeds),
                                  print_table=lambda _t: None, listeners=[bar])
            return {"test": test.name, "policy": test.policy, "gripper": test.gripper, "model": test.model,
                    "totals": rates_of(doc["totals"]), "per_level": {k: rates_of(v) for k, v in doc["per_level"].items()},
                    "per_object": {k: rates_of(v) for k, v in doc["per_object"].items()}}

        return Step(f"single-{test.name}", "single", 16 * s.per_object * len(s.single_seeds), run)

    def _clutter(self, row: plan.ClutterRow) -> Step:
        from controller.cycle.cell import build_world
        from controller.jobs.eval import eval_clutter
        from controller.jobs.progress import eval_progress

        s = self.scale

        def run() -> dict[str, Any]:
            sets = [f"gripper.type={row.gripper}", f"task.objects={s.objects}", f"task.trials={s.clutter_trials}",
                    f"task.attempts={s.clutter_attempts}", *self.policy_sets(row.policy, row.model, row.sets)]
            cfg = self.config(None, sets, f"clutter-{plan.slug(row.name)}")
            if row.policy == "truth" and not isinstance(build_world(cfg), SceneOracle):
                return {"row": row.name, "policy": row.policy, "gripper": row.gripper, "model": None,
                        "skipped": f"world.type '{cfg.world.type}' gives no ground truth"}
            with eval_progress(cfg, "clutter", list(s.clutter_seeds), enabled=self.progress) as bar:
                doc = eval_clutter(cfg, out=self.out / "eval" / "clutter" / plan.slug(row.name),
                                   seeds=list(s.clutter_seeds), print_table=lambda _t: None, listeners=[bar])
            return {"row": row.name, "policy": row.policy, "gripper": row.gripper, "model": row.model,
                    "totals": doc["totals"]}

        return Step(f"clutter-{plan.slug(row.name)}", "clutter",
                    s.clutter_trials * s.clutter_attempts * len(s.clutter_seeds), run)

    # ------------------------------------------------------------------ running
    def load(self, resume: bool) -> None:
        self.log.load(resume)

    def save(self) -> None:
        self.log.save()

    def run(self) -> dict[str, Any]:
        return self.log.run(self.steps(), COST_S)


def reproduce(scale: str | plan.Scale, out: str | Path, *, resume: bool = False, progress: bool = True,
              echo: Callable[[str], None] = print) -> Path:
    """Run (or continue) the programme; returns the report's path."""
    from controller.experiments.reproduce_report import write_report

    if isinstance(scale, str):
        if scale not in plan.SCALES:
            raise BadInput(f"--scale {scale}: allowed: {', '.join(plan.SCALES)}")
        scale = plan.SCALES[scale]
    out_dir = prepare_out_dir(out)
    programme = Programme(scale, out_dir, progress=progress, echo=echo)
    programme.load(resume)
    programme.save()
    done = programme.run()
    report = write_report(scale, out_dir, done)
    echo(f"wrote {report}")
    return report
