"""A resolved config for the simulated cell, built without the default file (tests, benchmarks)."""

from __future__ import annotations

from typing import Any

#: [world] overrides under which the arm goes exactly where it is sent (no execution or depth error)
EXACT_ARM = {"execution_error_m": 0.0, "execution_error_rad": 0.0, "depth_error_m": 0.0}


def sim_config(gripper: str = "rg6", objects: str = "ycb_l1", policy_type: str = "scripted", **sections: dict[str, Any]):
    from controller.config import build_config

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
