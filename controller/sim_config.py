"""A resolved config for the simulated cell, built without the default file (tests, benchmarks)."""

from __future__ import annotations

from typing import Any

from controller.config import Config, build_config


def sim_config(gripper: str = "rg6", objects: str = "ycb_l1", policy_type: str = "scripted", **sections: dict[str, Any]) -> Config:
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
