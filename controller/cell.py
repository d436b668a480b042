"""The cell's adapters, built from config through the registries, with their lifecycle and hot swaps."""

from __future__ import annotations

from typing import Any

from adapters.base import Gripper, World
from adapters.core.profiles import check_finger_config
from controller import registry
from controller.config import Config, build_config
from adapters.core.errors import ConfigError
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
    def check_gripper(self, name: Any) -> str:
        return check_finger_config(name)

    def swap_gripper(self, name: str) -> None:
        """Mount another finger configuration without restarting the world (call at a safe point)."""
        new = self._make_gripper(self.check_gripper(name))
        new.open()
        self.world.mount(new)
        old, self.gripper = self.gripper, new
        old.close()
        self.cfg = self.cfg.replace(gripper=self.cfg.gripper.model_copy(update={"type": name}))

    def check_policy(self, name: Any, model: Any = None) -> Config:
        """The config the policy swap would run with; ConfigError when the request is not valid."""
        if not isinstance(name, str):
            raise ConfigError(f"policy name: must be a string; known: {', '.join(registry.policies.names())}")
        if model is not None and not isinstance(model, str):
            raise ConfigError("policy model: must be a path string")
        raw = self.cfg.to_dict()
        section = {"type": name} if name != self.cfg.policy.type else dict(raw["policy"])
        if model is not None:
            section["model"] = model
        raw["policy"] = section
        return build_config(raw, "policy command")

    def swap_policy(self, cfg: Config) -> None:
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
