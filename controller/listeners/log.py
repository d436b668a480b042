"""Logs the cycle: transitions at debug, each attempt and each trial's end at info."""

from __future__ import annotations

import structlog

from controller.listeners.base import CycleListener

log = structlog.get_logger("graspcell.cycle")


class LogListener(CycleListener):
    def on_trial_start(self, runner) -> None:
        log.info("trial start", scene_seed=runner.scene_seed, gripper=runner.gripper_name, policy=runner.policy_name)

    def on_transition(self, runner, event, source, target, data) -> None:
        log.debug("transition", on=event, source=source, target=target)

    def on_attempt(self, runner, record) -> None:
        log.info("attempt", outcome=record["outcome"], t_c_s=round(record["t_c_s"], 4),
                 t_e_s=round(record["t_e_s"], 3), gripper=record["gripper"])

    def on_summary(self, runner, summary) -> None:
        if summary["done"]:
            log.info("trial end", reason=summary["reason"], attempts=summary["attempts"],
                     successes=summary["successes"], objects_left=summary["objects_left"])
