"""Logs the cycle: transitions at debug, each attempt and each trial's end at info."""

from __future__ import annotations

import structlog

from controller.cycle.listener import CycleListener

log = structlog.get_logger("graspcell.cycle")


class LogListener(CycleListener):
    def on_trial_start(self, view) -> None:
        log.info("trial start", scene_seed=view.scene_seed, gripper=view.gripper, policy=view.policy)

    def on_transition(self, view, event, source, target) -> None:
        log.debug("transition", on=event, source=source, target=target)

    def on_attempt(self, view, attempt) -> None:
        log.info("attempt", outcome=attempt.outcome.value, t_c_s=round(attempt.t_c_s, 4),
                 t_e_s=round(attempt.t_e_s, 3), gripper=attempt.gripper)

    def on_push(self, view, push) -> None:
        log.info("push", outcome=push.outcome.value, reason=push.push.push.reason if push.push else None,
                 t_e_s=round(push.t_e_s, 3), gripper=push.gripper)

    def on_summary(self, view, summary) -> None:
        if summary["done"]:
            log.info("trial end", reason=summary["reason"], attempts=summary["attempts"],
                     successes=summary["successes"], objects_left=summary["objects_left"])
