"""The `[gripper]` section and the physical profiles of the finger configurations."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from adapters.base import GripperProfile
from adapters.config import StrictModel

GripperName = Literal["rg6", "omni2", "omni4"]

PROFILES: dict[str, GripperProfile] = {
    # OnRobot RG6 with its rigid fingertips: 160 mm stroke, 25-120 N.
    "rg6": GripperProfile("rg6", fingers=2, stroke_m=0.160, finger_width_m=0.020,
                          min_width_m=0.002, soft=False, default_force_n=40.0),
    # Omni-adaptive soft fingers on the RG6: one per side (precise grasp) ...
    "omni2": GripperProfile("omni2", fingers=2, stroke_m=0.150, finger_width_m=0.025,
                            min_width_m=0.004, soft=True, default_force_n=30.0),
    # ... or two per side (power grasp), 40 mm between the fingers of a side.
    "omni4": GripperProfile("omni4", fingers=4, stroke_m=0.150, finger_width_m=0.065,
                            min_width_m=0.004, soft=True, default_force_n=30.0),
}


class GripperConfig(StrictModel):
    type: str = "omni4"
    """Finger configuration: rg6, omni2, omni4, or `scripted` (a scripted gripper; see `profile`)."""
    force_n: float | None = Field(default=None, gt=0, le=120)
    """Closing force limit, newtons; default: the finger configuration's own."""
    profile: GripperName = "omni4"
    """Only for `type = "scripted"`: which real configuration the scripted gripper answers as."""

    @property
    def config_id(self) -> str:
        return self.profile if self.type == "scripted" else self.type
