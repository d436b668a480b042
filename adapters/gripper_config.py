"""The `[gripper]` section (the finger configurations themselves are in adapters.core.profiles)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from adapters.core.config import StrictModel
from adapters.core.profiles import FINGER_CONFIGS

GripperName = Literal[FINGER_CONFIGS]  # type: ignore[valid-type]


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
