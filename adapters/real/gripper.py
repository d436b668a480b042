"""A finger configuration (rg6, omni2, omni4) on the real RG6.

The soft omni fingers are fingertips mounted on the RG6, not another device: each configuration is
a profile (footprint, stroke, force) plus the offset between the RG6's aluminium width and the
fingertips' own, driving the one RG6Driver the real world owns. A hot swap to `omni2` builds this
class with the omni2 profile over the same driver, so the cycle plans and reports with the fingers
that are on.
"""

from __future__ import annotations

import time

from adapters.base import Gripper
from adapters.core.errors import ConfigError
from adapters.core.profiles import PROFILES
from adapters.core.values import Grip
from adapters.gripper_config import GripperConfig
from adapters.real.rg6_modbus import MAX_WIDTH_M, RG6Driver, RG6Status


class RealGripper(Gripper):
    def __init__(self, section: GripperConfig, world, name: str):
        self.profile = PROFILES[name]
        self.force_n = section.force_n or self.profile.default_force_n
        offsets = world.cfg.compute_box.fingertip_offset_m
        if name not in offsets:
            raise ConfigError(f"world.compute_box.fingertip_offset_m: no offset for '{name}'; "
                              f"given for: {', '.join(sorted(offsets))}")
        self.offset_m = offsets[name]
        self.driver: RG6Driver = world.rg6
        self._last: RG6Status | None = None

    def _tips(self, status: RG6Status) -> float:
        """Fingertip width from the RG6's aluminium width."""
        self._last = status
        return max(0.0, status.width_m - self.offset_m)

    def release(self) -> float:
        opening = min(MAX_WIDTH_M, self.profile.stroke_m + self.offset_m)
        return self._tips(self.driver.move(opening, self.force_n))

    def grip(self, force_n: float) -> Grip:
        start = time.monotonic()
        status = self.driver.move(0.0, force_n)   # a force beyond the RG6's is refused, not clipped
        return Grip(self._tips(status), time.monotonic() - start, self.has_object())

    def width(self) -> float:
        return self._tips(self.driver.status())

    def has_object(self) -> bool:
        """The RG6's own grip-detected bit, from the last status read (a close that stalled on something)."""
        status = self._last if self._last is not None else self.driver.status()
        return status.grip_detected
