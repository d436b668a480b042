"""The cell's adapters, built from config through the registries, with their lifecycle and hot swaps.

The cell is the one owner of the live config: `cell.cfg` follows both hot swaps, and the runner,
the results and the bus's `info` read it there. Requests to swap are checked before they get here
(controller.commands.check_gripper / check_policy).
"""

from __future__ import annotations

from typing import Any

from adapters.base import Gripper, World
from controller import registry
from controller.config import Config
from policies.base import Policy


class Cell:
    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.world: World = registry.worlds.entry(cfg.world.type).factory_for(None)(cfg)
        self.gripper: Gripper = self._make_gripper(cfg.gripper.type)
        self.policy: Policy = self._make_policy(cfg)
        self.policy_name = cfg.policy.type
        self._opened = False

    # ------------------------------------------------------------ lifecycle
    def open(self) -> "Cell":
        self.world.open()
        self.gripper.open()
        self.world.mount(self.gripper)
        self.policy.load()
        self._opened = True
        return self

    def close(self) -> None:
        if self._opened:
            self._opened = False
            self.gripper.close()
            self.world.close()

    def __enter__(self) -> "Cell":
        return self.open()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------ hot swap
    def swap_gripper(self, name: str) -> None:
        """Mount another finger configuration (a checked name) without restarting the world (call at a safe point)."""
        new = self._make_gripper(name)
        new.open()
        self.world.mount(new)
        old, self.gripper = self.gripper, new
        old.close()
        self.cfg = self.cfg.replace(gripper=self.cfg.gripper.model_copy(update={"type": name}))

    def swap_policy(self, cfg: Config) -> None:
        """Plan with the policy `cfg` describes (from controller.commands.check_policy)."""
        policy = self._make_policy(cfg)
        policy.load()
        self.policy, self.policy_name, self.cfg = policy, cfg.policy.type, self.cfg.replace(policy=cfg.policy)

    # ------------------------------------------------------------ building
    def _make_gripper(self, name: str) -> Gripper:
        entry = registry.grippers.entry(name)
        return entry.factory_for(self.world.backend)(self.cfg, self.world, name)

    @staticmethod
    def _make_policy(cfg: Config) -> Policy:
        return registry.policies.entry(cfg.policy.type).factory_for(None)(cfg)
