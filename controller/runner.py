"""Drives the pick cycle: performs each state's work through bounded adapter calls and reports what
happened to the machine as an event. One machine per trial; listeners see every transition.

    runner = Runner(cfg, cell, listeners=[...])
    totals = runner.run(trials=1)
"""

from __future__ import annotations

import os
import random
import time
from itertools import count
from typing import Any

import structlog
from statemachine.exceptions import TransitionNotAllowed

from adapters.core.values import Observation, ToolTarget
from controller.bounded import BoundedCaller, pin_current_thread
from controller.cell import Cell
from controller.commands import CommandQueue, Request
from controller.config import Config
from adapters.core.errors import AdapterError, AdapterTimeout, ConfigError
from controller.failure_memory import FailureMemory
from controller.listeners.base import CycleListener, MachineBridge
from controller.machine import PickCycle
from controller.metrics import Tally
from controller.records import ChosenGrasp, attempt_record, trial_summary
from controller.verify import Verifier
from policies.base import tool_target

log = structlog.get_logger("graspcell.runner")


class Runner:
    def __init__(self, cfg: Config, cell: Cell, listeners: list[CycleListener] | None = None,
                 commands: CommandQueue | None = None, keep_records: bool = True):
        self.cfg = cfg
        self.cell = cell
        self.listeners = list(listeners or [])
        self.commands = commands or CommandQueue()
        self.cell_id = cfg.cell.id
        self.caller = BoundedCaller(pin_cpu=cfg.cycle.pin_cpu)
        self.verifier = Verifier(cfg.verify)
        self.memory = FailureMemory(cfg.cycle.failure_memory_px, cfg.cycle.failure_memory_angle_deg)
        self.machine: PickCycle | None = None
        self.trial = 0
        self.scene_seed = cfg.cell.seed
        self.objects_placed = 0
        self.objects_removed = 0
        self.objects_left: int | None = None
        self.keep_records = keep_records   # off for long collections: the listeners keep what they need
        self.records: list[dict[str, Any]] = []
        self.attempts_made = 0
        self.trial_tally = Tally()
        self.run_tally = Tally()
        self.summaries: list[dict[str, Any]] = []
        self.stopping = False
        self._pending_gripper: str | None = None
        self._pending_policy: Config | None = None
        self._observation: Observation | None = None
        self._baseline = None
        self._chosen: ChosenGrasp | None = None
        self._rng = random.Random(cfg.cell.seed)
        self._steps = {
            "idle": self._do_idle, "observe": self._do_observe, "plan": self._do_plan,
            "approach": self._do_approach, "close": self._do_close, "lift": self._do_lift,
            "verify": self._do_verify, "place": self._do_place, "reset": self._do_reset,
            "fault": self._do_fault, "paused": self._do_paused,
        }

    # ------------------------------------------------------------ context for listeners
    @property
    def gripper_name(self) -> str:
        return self.cell.gripper.name

    @property
    def policy_name(self) -> str:
        return self.cell.policy_name

    @property
    def state(self) -> str:
        return self.machine.state if self.machine else "idle"

    # ------------------------------------------------------------ the run
    def run(self, trials: int = 1, forever: bool = False) -> dict[str, Any]:
        self._emit("on_run_start", self)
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
        result = self.totals()
        self._emit("on_run_end", self, result)
        return result

    def run_trial(self, trial: int) -> str | None:
        self.trial = trial
        self.scene_seed = self.cfg.cell.seed + trial - 1
        self.trial_tally = Tally()
        self.objects_left = None
        self.memory.clear()
        self._rng = random.Random(self.scene_seed)
        c = self.cfg.cycle
        self.machine = PickCycle(
            trial=trial, budget=self.cfg.task.attempts,
            consecutive_failures_limit=c.consecutive_failures_limit,
            consecutive_faults_limit=c.consecutive_faults_limit,
            attempt_offset=self.attempts_made,
            listeners=[MachineBridge(self)],
        )
        structlog.contextvars.bind_contextvars(cell=self.cell_id, trial=trial, attempt=None)
        self._emit("on_trial_start", self)
        if self.stopping:
            self.machine.send("stop")
        while not self.machine.is_done:
            self._take_commands()
            if self.machine.is_done:
                break
            self._steps[self.machine.state]()
        summary = trial_summary(trial, self.trial_tally, objects_left=self.objects_left, done=True, reason=self.machine.end_reason)
        summary["scene_seed"] = self.scene_seed
        self.summaries.append(summary)
        self._emit("on_summary", self, summary)
        structlog.contextvars.unbind_contextvars("attempt")
        return self.machine.end_reason

    def totals(self) -> dict[str, Any]:
        out = self.run_tally.totals(placed=self.objects_placed, removed=self.objects_removed)
        out["trials"] = len(self.summaries)
        return out

    # ------------------------------------------------------------ one state's work each
    def _work(self, state: str, *calls):
        """The state's adapter calls, made in order in one bounded hand-off to the worker; their
        results, or None after the failure was routed to `fault`."""
        try:
            return self.caller.call_all(getattr(self.cfg.cycle.timeouts, state), calls)
        except AdapterTimeout as exc:
            self.machine.send("timed_out", error=str(exc))
        except AdapterError as exc:
            self.machine.send("failed", error=str(exc))
        return None

    def _do_idle(self) -> None:
        done = self._work("scene", (self.cell.world.new_scene, self.scene_seed))
        if done is None:
            return
        self.objects_placed += done[0]
        self.objects_left = done[0]
        self.machine.send("start")

    def _do_observe(self) -> None:
        self._apply_swaps()
        world = self.cell.world
        done = self._work("observe", (world.capture,), (world.verify_frame,), (world.objects_left,))
        if done is None:
            return
        self._observation, self._baseline, self.objects_left = done
        self.machine.send("observed", objects_left=self.objects_left, observation=self._observation)

    def _do_plan(self) -> None:
        obs = self._observation
        done = self._work("plan", (self.cell.policy.plan, obs))
        if done is None:
            return
        # t_c: the policy's own wall clock (measured where it ran) plus choosing among its grasps;
        # the hand-off to the worker thread is the cycle's overhead, measured by the cycle benchmark
        start = time.perf_counter()
        choice = self.memory.choose(done[0].grasps, self.cfg.policy.top_k, self._rng)
        t_c = done[0].t_c_s + time.perf_counter() - start
        if choice is None:
            self.machine.send("no_grasp", t_c_s=t_c)
            return
        grasp, rank = choice
        self._chosen = ChosenGrasp(grasp, self._target(grasp, obs), rank)
        self.machine.send("planned", grasp=self._chosen, t_c_s=t_c)

    def _do_approach(self) -> None:
        world = self.cell.world
        done = self._work("approach", (world.approach, self._chosen.target), (world.truth,))
        if done is None:
            return
        motion, truth = done
        if motion.collided:
            self.memory.remember(self._chosen.grasp)
            self.machine.send("collided", duration_s=motion.duration_s, peak_force_n=motion.peak_force_n, truth=truth)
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
        done = self._work("verify", (world.verify_frame,), (gripper.width,), (world.truth,))
        if done is None:
            return
        after, width, truth = done
        verdict = self.verifier.decide(gripper.profile, width, self._baseline, after)
        if verdict.ok:
            self.memory.clear()
            self.machine.send("verified_ok", verdict=verdict.as_dict(), truth=truth)
        else:
            self.memory.remember(self._chosen.grasp)
            self.machine.send("verified_empty", verdict=verdict.as_dict(), truth=truth)

    def _do_place(self) -> None:
        world = self.cell.world
        done = self._work("place", (world.place, self.cfg.task.place), (world.objects_left,))
        if done is None:
            return
        motion, left = done
        if self.objects_left is not None:
            self.objects_removed += max(0, self.objects_left - left)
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
        if request is not None:
            self._handle(request)

    # ------------------------------------------------------------ helpers
    def _target(self, grasp, obs: Observation) -> ToolTarget:
        return tool_target(grasp, obs, self.cfg.policy.pick_height_m)

    def _apply_swaps(self) -> None:
        if self._pending_gripper is not None:
            name, self._pending_gripper = self._pending_gripper, None
            try:
                self.caller.call(self.cfg.cycle.timeouts.observe, self.cell.swap_gripper, name)
                self.cfg = self.cfg.replace(gripper=self.cell.cfg.gripper)   # results record the swap
                log.info("gripper swapped", gripper=name)
            except AdapterError as exc:
                log.error("gripper swap failed", gripper=name, error=str(exc))
        if self._pending_policy is not None:
            cfg, self._pending_policy = self._pending_policy, None
            try:
                self.caller.call(self.cfg.cycle.timeouts.plan, self.cell.swap_policy, cfg)
                self.cfg = self.cfg.replace(policy=cfg.policy)
                log.info("policy swapped", policy=cfg.policy.type)
            except AdapterError as exc:
                log.error("policy swap failed", policy=cfg.policy.type, error=str(exc))

    # ------------------------------------------------------------ requests from outside
    def pending(self) -> dict[str, Any]:
        """Requests taken but not applied yet (read from other threads; informational)."""
        m = self.machine
        out: dict[str, Any] = {}
        if m is not None and m.pause_requested:
            out["pause"] = True
        if self.stopping or (m is not None and m.end_requested):
            out["stop"] = (m.end_requested if m is not None and m.end_requested else "stopped")
        gripper, policy = self._pending_gripper, self._pending_policy
        if gripper is not None:
            out["gripper"] = gripper
        if policy is not None:
            out["policy"] = policy.policy.type
        return out

    def request(self, kind: str, **args: Any) -> None:
        """Thread-safe: queue a request for the runner thread."""
        self.commands.put(kind, **args)

    def _take_commands(self) -> None:
        for request in self.commands.drain():
            self._handle(request)

    def _handle(self, request: Request) -> None:
        kind = request.kind
        try:
            if kind == "pause":
                self.machine.send("pause")
            elif kind == "resume":
                self.machine.send("resume")
            elif kind in ("stop", "reset"):
                if kind == "stop":
                    self.stopping = True
                self.machine.send("stop", reason="stopped" if kind == "stop" else "reset")
            elif kind == "gripper":
                self._pending_gripper = self.cell.check_gripper(request.args.get("name"))
            elif kind == "policy":
                self._pending_policy = self.cell.check_policy(request.args.get("name"), request.args.get("model"))
            else:
                log.warning("unknown request ignored", request=kind)
        except TransitionNotAllowed:
            log.info("request not applicable now", request=kind, state=self.state)
        except ConfigError as exc:
            log.warning("request refused", request=kind, error=str(exc))

    # ------------------------------------------------------------ listener plumbing
    def _transitioned(self, event: str, source: str, target: str, data: dict[str, Any]) -> None:
        m = self.machine
        structlog.contextvars.bind_contextvars(attempt=m.attempt_number)
        self._emit("on_transition", self, event, source, target, data)
        finished = m.take_finished()
        if finished is not None:
            record = attempt_record(finished, trial=self.trial, gripper=self.gripper_name,
                                    policy=self.policy_name, scene_seed=self.scene_seed,
                                    objects=self.cfg.task.objects)
            self.attempts_made += 1
            if self.keep_records:
                self.records.append(record)
            self.trial_tally.add(record)
            self.run_tally.add(record)
            self._emit("on_attempt", self, record)
            summary = trial_summary(self.trial, self.trial_tally, objects_left=self.objects_left,
                                    done=False, reason=None)
            self._emit("on_summary", self, summary)

    def _emit(self, hook: str, *args: Any) -> None:
        for listener in self.listeners:
            getattr(listener, hook)(*args)
