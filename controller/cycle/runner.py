"""Drives the pick cycle: performs each state's work through bounded adapter calls and reports what
happened to the machine as an event. One machine per trial; listeners see every transition.

    runner = Runner(cell, listeners=[...], commands=CommandQueue())
    totals = runner.run(trials=1)
    runner.scoreboard.records, runner.scoreboard.summaries

The runner owns the cycle's state; the cell owns the live config (`runner.cfg` is `cell.cfg`); the
scoreboard (controller/cycle/scoreboard.py) keeps the records and tallies. After every change
the runner builds one `CycleView`, hands it to each listener and publishes it on its command queue,
where threads outside (the bus's command desk) read it.
"""

from __future__ import annotations

import os
import random
import time
from dataclasses import replace
from itertools import count
from typing import Any

import structlog
from statemachine.exceptions import TransitionNotAllowed

from adapters.core.errors import AdapterError, AdapterTimeout, Aborted, ConfigError
from adapters.base import Oracle
from adapters.core.values import Observation, PushOutcome, ToolTarget
from controller.cycle.bounded import BoundedCaller, pin_current_thread
from controller.cycle.cell import Cell
from controller.cycle.commands import TABLE, CommandQueue, Request
from controller.config.compose import Config
from controller.cycle.failure_memory import FailureMemory
from controller.cycle.listener import CycleListener, CycleView, MachineBridge
from controller.cycle.scoreboard import Scoreboard
from controller.cycle.machine import PickCycle
from controller.cycle.push_check import push_moved
from controller.cycle.records import Attempt, ChosenGrasp, ChosenPush, Plan, PushAttempt
from controller.cycle.verify import Verifier
from policies.base import push_target, tool_target

log = structlog.get_logger("graspcell.runner")


class Runner:
    def __init__(self, cell: Cell, listeners: list[CycleListener] | None = None, *,
                 commands: CommandQueue | None = None, scoreboard: Scoreboard | None = None,
                 keep_records: bool = True):
        cfg = cell.cfg
        self.cell = cell
        self.commands = commands or CommandQueue()
        self.scoreboard = scoreboard or Scoreboard(keep_records=keep_records)
        self.listeners = [self.scoreboard, *(listeners or [])]   # the scoreboard first: summaries read it
        self.caller = BoundedCaller(pin_cpu=cfg.cycle.pin_cpu, abort=self.commands.abort_requested)
        self.verifier = Verifier(cfg.verify)
        self.memory = FailureMemory(cfg.cycle.failure_memory_px, cfg.cycle.failure_memory_angle_deg)
        self.machine: PickCycle | None = None
        self.view: CycleView | None = None
        self.trial = 0
        self.scene_seed = cfg.cell.seed
        self.objects_left: int | None = None
        self.stopping = False
        self.trials_ended_on_faults = 0                 # trials whose faults in a row ended them
        self.last_fault_ending: tuple[int, str] | None = None   # (trial, its last fault) of the latest such
        self._pending_gripper: str | None = None
        self._pending_policy: Config | None = None
        self._observation: Observation | None = None
        self._baseline = None
        self._chosen: ChosenGrasp | None = None
        self._push: ChosenPush | None = None
        self._ending: dict[str, Any] = {}      # what the attempt's last steps saw: verdict, truth, views
        self._rng = random.Random(cfg.cell.seed)
        self._steps = {
            "idle": self._do_idle, "observe": self._do_observe, "plan": self._do_plan,
            "approach": self._do_approach, "close": self._do_close, "lift": self._do_lift,
            "verify": self._do_verify, "place": self._do_place, "reset": self._do_reset,
            "push": self._do_push, "fault": self._do_fault, "paused": self._do_paused,
        }

    @property
    def cfg(self) -> Config:
        """The live config: the cell's, which follows the hot swaps."""
        return self.cell.cfg

    # ------------------------------------------------------------ the run
    def run(self, trials: int | None = None, forever: bool = False) -> dict[str, Any]:
        """Trials until `trials` (default `[task] trials`) have ended, or forever, or a stop; the totals."""
        trials = trials or self.cfg.task.trials
        self._emit("on_run_start", self._publish())
        unpinned = pin_current_thread(self.cfg.cycle.pin_cpu)
        try:
            done_trials = 0
            for trial in count(1):
                reason = self.run_trial(trial)
                done_trials += reason != "reset"
                if self.stopping or (not forever and done_trials >= trials and reason != "reset"):
                    break
        finally:
            self.caller.close()
            if unpinned is not None:
                os.sched_setaffinity(0, unpinned)
        result = self.scoreboard.totals()
        self._emit("on_run_end", self.view, result)
        return result

    def run_trial(self, trial: int) -> str | None:
        cfg = self.cfg
        self.trial = trial
        self.scene_seed = cfg.cell.seed + trial - 1
        self.objects_left = None
        self.memory.clear()
        self._rng = random.Random(self.scene_seed)
        c = cfg.cycle
        self.machine = PickCycle(
            trial=trial, budget=cfg.task.attempts,
            consecutive_failures_limit=c.consecutive_failures_limit,
            consecutive_faults_limit=c.consecutive_faults_limit,
            consecutive_pushes_limit=c.consecutive_pushes_limit,
            attempt_offset=self.scoreboard.attempts, push_offset=self.scoreboard.pushes,
            listeners=[MachineBridge(self._transitioned)],
        )
        structlog.contextvars.bind_contextvars(cell=cfg.cell.id, trial=trial, attempt=None)
        self._emit("on_trial_start", self._publish())
        if self.stopping:
            self.machine.send("stop")
        while not self.machine.is_done:
            self._take_commands()
            if self.machine.is_done:
                break
            self._steps[self.machine.state]()
        if self.machine.end_reason == "faults":
            self.trials_ended_on_faults += 1
            self.last_fault_ending = (trial, self.machine.fault_reason or "fault")
        summary = self.scoreboard.summary(self.view, done=True, reason=self.machine.end_reason)
        self._emit("on_summary", self.view, summary)
        structlog.contextvars.unbind_contextvars("attempt")
        return self.machine.end_reason

    # ------------------------------------------------------------ one state's work each
    def _work(self, state: str, *calls):
        """The state's adapter calls, made in order in one bounded hand-off to the worker; their
        results, or None after the failure was routed to `fault`.

        The bound counts from when the calls start. Queued behind a call that overran (already one
        fault), they wait for it up to `consecutive_faults_limit` bounds of their own, so that a
        hung call that comes back is one fault, not one more for each state that waited on it; one
        that stays hung counts again after each such wait, so that the faults limit ends the trial."""
        cycle = self.cfg.cycle
        bound = getattr(cycle.timeouts, state)
        try:
            return self.caller.call_all(bound, calls, state=self.machine.state,
                                        wait_s=bound * cycle.consecutive_faults_limit)
        except AdapterTimeout as exc:
            self.machine.send("timed_out", error=str(exc))
        except AdapterError as exc:
            self.machine.send("failed", error=str(exc))
        return None

    def _do_idle(self) -> None:
        done = self._work("scene", (self.cell.world.new_scene, self.scene_seed))
        if done is None:
            return
        self.objects_left = done[0]
        self.machine.send("start")

    def _do_observe(self) -> None:
        self._apply_swaps()
        world = self.cell.world
        calls = [(world.capture,), (world.verify_frame,), (world.objects_left,)]
        if self.cell.needs_scene_truth:
            calls += [(world.scene_truth,), (world.true_depth,)]
        done = self._work("observe", *calls)
        if done is None:
            return
        self._observation, self._baseline, self.objects_left, *truth = done
        if truth:   # an oracle's frame: the objects and the depth before the camera model
            self._observation = replace(self._observation, scene=truth[0], true_depth=truth[1])
        self._emit("on_observe", self.view, self._observation)
        self.machine.send("observed", objects_left=self.objects_left)

    def _do_plan(self) -> None:
        obs = self._observation
        done = self._work("plan", (self.cell.policy.plan, obs))
        if done is None:
            return
        # t_c: the policy's own wall clock (measured where it ran) plus choosing among its grasps;
        # the hand-off to the worker thread is the cycle's overhead, measured by the cycle benchmark
        start = time.perf_counter()
        c = self.cfg.cycle
        choice = self.memory.choose(done[0].grasps, c.top_k, self._rng, weighted=c.explore_weighted,
                                    random_share=c.explore_random)
        t_c = done[0].t_c_s + time.perf_counter() - start
        self._chosen = None if choice is None else ChosenGrasp(choice[0], self._target(choice[0], obs), choice[1])
        self._push = None
        self._ending = {}
        if self._chosen is None and self.cell.push_rule is not None and self.machine.may_push():
            pushed = self._work("plan", (self._choose_push, obs))
            if pushed is None:
                return
            self._push, push_t_c = pushed[0]
            t_c += push_t_c
        if self._chosen is not None:
            self.machine.send("planned", grasp=self._chosen, t_c_s=t_c)
        elif self._push is not None:
            self.machine.send("push_planned", push=self._push, t_c_s=t_c)
        else:
            self.machine.send("no_grasp")
        # after the transition, so that the view numbers the attempt (or push) the plan begins
        self._emit("on_plan", self.view, Plan(obs, self._chosen, done[0].quality, t_c, self._push))

    def _choose_push(self, obs: Observation) -> tuple[ChosenPush | None, float]:
        """The push rule's choice for `obs` (None: no push would help) and its wall clock."""
        start = time.perf_counter()
        push = self.cell.push_rule.choose(obs)
        chosen = None if push is None else ChosenPush(push, push_target(push, obs))
        return chosen, time.perf_counter() - start

    def _do_push(self) -> None:
        """Close the fingers, push, and take the frame the outcome is judged on (the reset that
        follows opens the fingers and homes)."""
        world, gripper = self.cell.world, self.cell.gripper
        force = self.cfg.gripper.force_n or gripper.profile.default_force_n
        done = self._work("push", (gripper.grip, force), (world.push, self._push.target), (world.capture,),
                          *self._truth_call())
        if done is None:
            return
        grip, motion, after = done[:3]
        moved = push_moved(self._observation, after, self._push)   # judged on a force stop too
        outcome = PushOutcome.COLLISION if motion.collided else PushOutcome.MOVED if moved else PushOutcome.NO_MOVE
        if moved:
            self.memory.clear()   # what failed before may stand elsewhere now
        self._ending = {"truth": done[3] if len(done) > 3 else None, "after": after, "moved": moved}
        self.machine.send("pushed", duration_s=grip.duration_s + motion.duration_s, outcome=outcome)

    def _do_approach(self) -> None:
        world = self.cell.world
        done = self._work("approach", (world.approach, self._chosen.target), *self._truth_call())
        if done is None:
            return
        motion, truth = done[0], (done[1] if len(done) > 1 else None)
        if motion.collided:
            self.memory.remember(self._chosen.grasp)
            self._ending = {"truth": truth}
            self.machine.send("collided", duration_s=motion.duration_s)
        else:
            self.machine.send("reached", duration_s=motion.duration_s)

    def _do_close(self) -> None:
        gripper = self.cell.gripper
        done = self._work("close", (gripper.grip, self.cfg.gripper.force_n or gripper.profile.default_force_n))
        if done is not None:
            self.machine.send("closed", duration_s=done[0].duration_s, has_object=done[0].has_object)

    def _do_lift(self) -> None:
        done = self._work("lift", (self.cell.world.lift,))
        if done is not None:
            self.machine.send("lifted", duration_s=done[0].duration_s)

    def _do_verify(self) -> None:
        world, gripper = self.cell.world, self.cell.gripper
        done = self._work("verify", (world.verify_frame,), (gripper.width,), *self._truth_call())
        if done is None:
            return
        after, width, truth = done[0], done[1], (done[2] if len(done) > 2 else None)
        verdict = self.verifier.decide(gripper.profile, width, self._baseline, after)
        self._ending = {"verdict": verdict.as_dict(), "truth": truth, "views": (self._baseline, after)}
        if verdict.ok:
            self.memory.clear()
            self.machine.send("verified_ok")
        else:
            self.memory.remember(self._chosen.grasp)
            self.machine.send("verified_empty")

    def _do_place(self) -> None:
        world = self.cell.world
        done = self._work("place", (world.place, self.cfg.task.place), (world.objects_left,))
        if done is None:
            return
        motion, left = done
        self.objects_left = left
        self.machine.send("placed", duration_s=motion.duration_s, objects_left=left)

    def _do_reset(self) -> None:
        if self._work("reset", (self.cell.gripper.release,), (self.cell.world.home,)) is not None:
            self.machine.send("reset_done")

    def _do_fault(self) -> None:
        log.warning("fault", reason=self.machine.fault_reason, in_a_row=self.machine.consecutive_faults)
        self.machine.send("recover")

    def _do_paused(self) -> None:
        request = self.commands.wait(timeout_s=0.5)
        if self.commands.abort_requested.is_set():
            raise Aborted("stopped at once")
        if request is not None:
            self._handle(request)

    # ------------------------------------------------------------ helpers
    def _truth_call(self) -> tuple[tuple[Any, ...], ...]:
        """The ground-truth call for the records, on a world that has one (adapters.base.Oracle)."""
        world = self.cell.world
        return ((world.truth,),) if isinstance(world, Oracle) else ()

    def _target(self, grasp, obs: Observation) -> ToolTarget:
        if obs.true_depth is not None and self.cell.policy.needs_scene_truth:
            # the ceiling's grasp height from the simulator's own depth, as its footprints are exact:
            # an upper bound does not inherit the sensor's noise and holes (docs/calibration.md)
            obs = replace(obs, depth=obs.true_depth)
        return tool_target(grasp, obs, self.cfg.cycle.pick_height_m)

    def _apply_swaps(self) -> None:
        if self._pending_gripper is None and self._pending_policy is None:
            return
        timeouts = self.cfg.cycle.timeouts
        if self._pending_gripper is not None:
            name, self._pending_gripper = self._pending_gripper, None
            try:
                self.caller.call(timeouts.observe, self.cell.swap_gripper, name)
                log.info("gripper swapped", gripper=name)
            except AdapterError as exc:
                log.error("gripper swap failed", gripper=name, error=str(exc))
        if self._pending_policy is not None:
            cfg, self._pending_policy = self._pending_policy, None
            try:
                self.caller.call(timeouts.plan, self.cell.swap_policy, cfg)
                log.info("policy swapped", policy=cfg.policy.type)
            except AdapterError as exc:   # a bad model file or a policy the world cannot serve (wrapped by the caller)
                log.error("policy swap failed", policy=cfg.policy.type, error=str(exc))
        self._publish()

    # ------------------------------------------------------------ requests (controller.cycle.commands.TABLE)
    def _take_commands(self) -> None:
        if self.commands.abort_requested.is_set():
            raise Aborted("stopped at once")
        for request in self.commands.drain():
            self._handle(request)

    def _handle(self, request: Request) -> None:
        kind = request.kind
        command = TABLE.get(kind)
        if command is None or command.apply is None:
            log.warning("unknown request ignored", request=kind)
            return
        try:
            command.apply(self, request.args)
        except TransitionNotAllowed:
            log.info("request not applicable now", request=kind, state=self.machine.state)
        except ConfigError as exc:
            log.warning("request refused", request=kind, error=str(exc))
        self._publish()

    # what the commands act on (controller.cycle.commands.Steerable)
    def send(self, event: str, **data: Any) -> None:
        self.machine.send(event, **data)

    def stop_run(self) -> None:
        self.stopping = True

    def hold_gripper(self, name: str) -> None:
        self._pending_gripper = name

    def hold_policy(self, cfg: Config) -> None:
        self._pending_policy = cfg

    # ------------------------------------------------------------ listener plumbing
    def _publish(self) -> CycleView:
        """Build the cycle's snapshot once, keep it for the listeners and publish it to other threads."""
        m, cell = self.machine, self.cell
        policy = self._pending_policy
        view = CycleView(   # positional, in the order of its fields: this runs on every transition
            cell.cfg.cell.id, self.trial, self.scene_seed,
            m.current_state_value if m is not None else "idle",               # state
            m.attempt_number if m is not None else None,                       # attempt
            cell.gripper.name, cell.policy_name, self.objects_left,
            m is not None and m.pause_requested,                               # pause_requested
            m.end_requested if m is not None else None,                        # end_requested
            self.stopping, self._pending_gripper,
            policy.policy.type if policy is not None else None,                # pending_policy
            cell.cfg,
            m.push_number if m is not None else None)                          # push
        self.view = view
        self.commands.publish(view)
        return view

    def _transitioned(self, event: str, source: str, target: str) -> None:
        view = self._publish()
        structlog.contextvars.bind_contextvars(attempt=view.attempt)
        self._emit("on_transition", view, event, source, target)
        finished = self.machine.take_finished()
        if finished is not None and finished.kind == "push":
            ending, self._ending = self._ending, {}
            push = PushAttempt(
                finished.number, view.trial, view.scene_seed, view.cfg.task.objects, view.gripper, view.policy,
                finished.grasp, finished.outcome, finished.t_c_s, finished.t_e_s, observation=self._observation,
                after=ending.get("after"), moved=ending.get("moved"), truth=ending.get("truth"), fault=finished.fault)
            self._emit("on_push", view, push)
            self._emit("on_summary", view, self.scoreboard.summary(view, done=False, reason=None))
        elif finished is not None:
            ending, self._ending = self._ending, {}
            attempt = Attempt(
                finished.number, view.trial, view.scene_seed, view.cfg.task.objects, view.gripper, view.policy,
                finished.grasp, finished.outcome, finished.t_c_s, finished.t_e_s, observation=self._observation,
                verdict=ending.get("verdict"), truth=ending.get("truth"), views=ending.get("views"),
                fault=finished.fault)
            self._emit("on_attempt", view, attempt)
            self._emit("on_summary", view, self.scoreboard.summary(view, done=False, reason=None))

    def _emit(self, hook: str, *args: Any) -> None:
        for listener in self.listeners:
            getattr(listener, hook)(*args)
