"""The cell's adapters, built from config through the registries, with their lifecycle and hot swaps.

The cell is the one owner of the live config: `cell.cfg` follows both hot swaps, and the runner,
the results and the bus's `info` read it there. Requests to swap are checked before they get here
(adapters.core.profiles.check_finger_config, controller.cycle.commands.check_policy).
"""

from __future__ import annotations

from typing import Any

from adapters.base import Gripper, Pusher, SceneOracle, World
from adapters.gripper_config import GripperConfig
from adapters.core.errors import ConfigError
from controller.config import registry
from controller.config.compose import Config
from policies.base import Policy, PushRule


def build_world(cfg: Config) -> World:
    """The world `[world] type` names, from its own section and the cell's context."""
    return registry.worlds.entry(cfg.world.type).factory_for(None)(cfg.world, cfg.context)


def build_gripper(section: GripperConfig, world: World, name: str | None = None) -> Gripper:
    """The finger configuration `name` (default: the section's type), made for the world's backend."""
    name = name or section.type
    return registry.grippers.entry(name).factory_for(world.backend)(section, world, name)


def build_policy(cfg: Config) -> Policy:
    """The policy `[policy] type` names, from its own section and the cell's context."""
    return registry.policies.entry(cfg.policy.type).factory_for(None)(cfg.policy, cfg.context)


def check_fits(policy: Policy, world: World, policy_type: str, world_type: str) -> None:
    """ConfigError when the policy needs what the world cannot give (ground truth on a real cell)."""
    if policy.needs_scene_truth and not isinstance(world, SceneOracle):
        raise ConfigError(f"policy.type: '{policy_type}' reads the simulator's ground truth (an upper bound, "
                          f"not a policy for a real cell); world '{world_type}' has none: use world.type = pybullet")
    if world.backend == "real":
        from controller.cycle.sim_to_real import warn_if_sim_trained

        warn_if_sim_trained(getattr(getattr(policy, "cfg", None), "model", ""), world.backend)


def build_push_rule(cfg: Config, world: World) -> PushRule | None:
    """The push rule `[policy] push` asks for (None when off); ConfigError on a world that cannot push."""
    if not cfg.policy.push:
        return None
    if not isinstance(world, Pusher):
        raise ConfigError(f"policy.push: world '{cfg.world.type}' cannot push (it is no adapters.base.Pusher); "
                          "set policy.push = false")
    from policies.push import push_rule_for

    return push_rule_for(cfg.policy)


class Cell:
    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.world: World = build_world(cfg)
        self.gripper: Gripper = build_gripper(cfg.gripper, self.world)
        self.policy: Policy = build_policy(cfg)
        check_fits(self.policy, self.world, cfg.policy.type, cfg.world.type)
        self.push_rule: PushRule | None = build_push_rule(cfg, self.world)
        self.policy_name = cfg.policy.type
        self._opened = False

    @property
    def needs_scene_truth(self) -> bool:
        """Whether the policy or the push rule plans from the simulator's ground truth."""
        return self.policy.needs_scene_truth or (self.push_rule is not None and self.push_rule.needs_scene_truth)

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
        cfg = self.cfg.derive({"gripper": {"type": name}}, source="gripper swap")
        new = build_gripper(cfg.gripper, self.world)
        new.open()
        self.world.mount(new)
        old, self.gripper = self.gripper, new
        old.close()
        self.cfg = cfg

    def swap_policy(self, cfg: Config) -> None:
        """Plan with the policy `cfg` describes (from controller.cycle.commands.check_policy)."""
        policy = build_policy(cfg)
        check_fits(policy, self.world, cfg.policy.type, self.cfg.world.type)
        push_rule = build_push_rule(cfg, self.world)
        policy.load()
        self.policy, self.policy_name, self.cfg = policy, cfg.policy.type, self.cfg.replace(policy=cfg.policy)
        self.push_rule = push_rule
