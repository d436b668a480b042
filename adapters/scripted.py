"""The scripted world and gripper: real adapters that produce the outcomes they are told to.

They exist for fast tests and dry runs of every path of the cycle, and obey the same interfaces as
the pybullet and real cells. The world's `script` is consumed one entry per cycle (at capture) and
cycled; an entry is an outcome, optionally with the state whose call it affects:

    script = ["success", "empty", "dropped", "collision", "timeout:lift", "error:observe"]

`timeout[:state]` blocks that state's call for `hang_s` (default state: approach), `error[:state]`
raises in it (default: close); the fault happens once per entry, and until it does the cycle goes as
for `success` (as for `empty` when the fault is in reset, so that the cycle passes through reset).
The scripted gripper answers as `rg6`, `omni2` or `omni4`; fingers closed at home (the close
before a push: no approach since the frame) hold nothing and meet no scripted close fault.
Motions report the configured durations without waiting, unless `real_time` is set.

The world is a `Pusher`. Its `push_script` is consumed one entry per push and cycled, as the
grasp script is per cycle:

    push_script = ["moved", "no_move", "collision", "timeout", "error"]

`moved` changes what the camera sees along the pushed corridor (every frame after it shows the
change: the next `capture()`'s colour differs by far more than 30 grey levels there; the frame has no
depth), `no_move` changes nothing, `collision` reports the push stopped by force and changes nothing,
`timeout[:push]` blocks the push call for `hang_s`, `error[:push]` raises in it.
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from adapters.core.values import Grip, Motion, Observation, Outcome, PushOutcome, PushTarget, ToolTarget

from adapters.base import Gripper, NamedObjects, Oracle, Pusher, World
from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.core.config import AdapterConfig, CellContext
from adapters.core.profiles import PROFILES, check_finger_config
from adapters.core.errors import ConfigError
from adapters.gripper_config import GripperConfig

FAULT_STATES = ("observe", "approach", "close", "lift", "verify", "place", "reset")
#: the shipped object sets (as the pybullet world's catalogue names them) and their sizes; the scripted world names their objects `<set>:object<k>`
SCRIPTED_SETS = {"toys": 25, "ycb_l1": 8, "ycb_l2": 8}
_DEFAULT_FAULT_STATE = {"timeout": "approach", "error": "close"}
#: half the width of the band of the frame a `moved` push changes, either side of the pushed segment,
#: on the table: wider than any finger configuration's closed fingers (omni4's 65 mm across)
PUSH_BAND_M = 0.05
PUSH_BAND_MIN_PX = 3


class ScriptedFault(Exception):
    """What a scripted `error` entry raises inside an adapter call."""


class ScriptedWorldConfig(AdapterConfig):
    type: Literal["scripted"] = "scripted"
    script: list[str] = ["success"]
    """Outcomes, one per cycle, cycled: success, empty, dropped, collision, timeout[:state], error[:state]."""
    hang_s: float = Field(default=60.0, gt=0, le=86400)
    """How long a `timeout` entry blocks its call (the state's bound should be shorter)."""
    approach_s: float = Field(default=3.0, ge=0)
    """Reported durations of the motions, seconds."""
    close_s: float = Field(default=1.5, ge=0)
    """Reported duration of the close, seconds."""
    lift_s: float = Field(default=3.5, ge=0)
    """Reported duration of the lift, seconds."""
    place_s: float = Field(default=3.0, ge=0)
    """Reported duration of the place, seconds."""
    home_s: float = Field(default=2.0, ge=0)
    """Reported duration of the way home, seconds."""
    push_script: list[str] = ["moved"]
    """Push results, one per push, cycled: moved, no_move, collision, timeout[:push], error[:push]."""
    push_s: float = Field(default=6.0, ge=0)
    """Reported duration of a push (home to above the start, the descent, the push, home), seconds."""
    real_time: bool = False
    """Wait the reported durations (demos); off: return at once."""
    frame_px: int = Field(default=96, ge=48, le=512)
    """Side of the synthetic frames."""

    @field_validator("script")
    @classmethod
    def _known_entries(cls, script: list[str]) -> list[str]:
        if not script:
            raise ValueError("must list at least one outcome")
        for entry in script:
            parse_entry(entry)
        return script

    @field_validator("push_script")
    @classmethod
    def _known_push_entries(cls, script: list[str]) -> list[str]:
        if not script:
            raise ValueError("must list at least one push result")
        for entry in script:
            parse_push_entry(entry)
        return script


def parse_entry(entry: str) -> tuple[Outcome, str | None]:
    name, _, state = entry.partition(":")
    try:
        outcome = Outcome(name)
    except ValueError:
        raise ValueError(f"'{entry}': outcomes are {', '.join(o.value for o in Outcome)}") from None
    if outcome in (Outcome.TIMEOUT, Outcome.ERROR):
        state = state or _DEFAULT_FAULT_STATE[outcome.value]
        if state not in FAULT_STATES:
            raise ValueError(f"'{entry}': a fault may be put in {', '.join(FAULT_STATES)}")
        return outcome, state
    if state:
        raise ValueError(f"'{entry}': only timeout and error take a state")
    return outcome, None


def parse_push_entry(entry: str) -> PushOutcome:
    """A push script's entry: moved, no_move, collision, timeout[:push] or error[:push]."""
    name, _, state = entry.partition(":")
    try:
        outcome = PushOutcome(name)
    except ValueError:
        raise ValueError(f"'{entry}': push results are {', '.join(o.value for o in PushOutcome)}") from None
    if state and (outcome not in (PushOutcome.TIMEOUT, PushOutcome.ERROR) or state != "push"):
        raise ValueError(f"'{entry}': only timeout and error take a state, and a push's is push")
    return outcome


class ScriptedWorld(World, Oracle, NamedObjects, Pusher):
    backend = "scripted"

    def __init__(self, cfg: ScriptedWorldConfig, context: CellContext):
        self.cfg = cfg
        self.num_objects = context.num_objects
        side = self.cfg.frame_px
        k = Intrinsics.d435().scaled(side, side)
        self.camera = CameraModel(k, overhead_pose(context.camera.height_m))
        self._entries = [parse_entry(e) for e in self.cfg.script]
        self._next = 0
        self._left = 0
        self._current: tuple[Outcome, str | None] = (Outcome.SUCCESS, None)
        self._fault_done = False
        self._lifted = False
        self._holding = False
        self._frame = 0
        self.gripper: Gripper | None = None
        self._empty_frame = np.full((side, side), 128, np.uint8)
        self._held_frame = self._empty_frame.copy()
        self._held_frame[side // 4: 3 * side // 4, side // 4: 3 * side // 4] = 40
        self._rgb = np.full((side, side, 3), 255, np.uint8)
        self._push_entries = [parse_push_entry(e) for e in self.cfg.push_script]
        self._push_next = 0
        self._pushed: PushOutcome | None = None   # the last push's scripted result, until the next approach
        self._approached = False                  # an approach since the last frame (else a close is at home)

    # --- the script
    @property
    def outcome(self) -> Outcome:
        """The outcome the current cycle is scripted to have."""
        return self._current[0]

    @property
    def grasps_object(self) -> bool:
        """Whether the fingers close on an object in the current cycle."""
        outcome, where = self._current
        if outcome in (Outcome.TIMEOUT, Outcome.ERROR):
            return where != "reset"
        return outcome in (Outcome.SUCCESS, Outcome.DROPPED)

    def _fault_here(self, state: str) -> None:
        outcome, where = self._current
        if where != state or self._fault_done:
            return
        self._fault_done = True
        if outcome is Outcome.ERROR:
            raise ScriptedFault(f"scripted error in {state}")
        time.sleep(self.cfg.hang_s)

    def _motion(self, seconds: float, collided: bool = False) -> Motion:
        if self.cfg.real_time and seconds:
            time.sleep(seconds)
        return Motion(seconds, collided=collided, peak_force_n=50.0 if collided else 0.0)

    # --- World
    def new_scene(self, seed: int) -> int:
        self._left = self.num_objects
        self._holding = False
        return self._left

    def capture(self) -> Observation:
        self._current = self._entries[self._next % len(self._entries)]
        self._next += 1
        self._fault_done = False
        self._lifted = False
        self._approached = False
        self._fault_here("observe")
        self._frame += 1
        # no depth: the scripted frame draws no objects, and a flat depth image would tell a policy
        # that judges by depth (the learned policies' floor gate) that the bin is empty
        return Observation(self._rgb, None, self.camera, (0, 0, self.cfg.frame_px, self.cfg.frame_px), self._frame)

    def verify_frame(self) -> np.ndarray:
        if self._lifted:  # the baseline frame taken at observe is not the verify step
            self._fault_here("verify")
        return self._held_frame if self._holding else self._empty_frame

    def objects_left(self) -> int:
        return self._left

    def mount(self, gripper: Gripper) -> None:
        self.gripper = gripper

    def approach(self, target: ToolTarget) -> Motion:
        self._approached = True
        self._pushed = None
        self._fault_here("approach")
        return self._motion(self.cfg.approach_s, collided=self.outcome is Outcome.COLLISION)

    def lift(self) -> Motion:
        self._fault_here("lift")
        self._lifted = True
        if self.outcome is Outcome.DROPPED:
            self._holding = False
        return self._motion(self.cfg.lift_s + self.cfg.home_s)

    def place(self, mode: str) -> Motion:
        self._fault_here("place")
        if self._holding and mode == "bin":
            self._left = max(0, self._left - 1)
        self._holding = False
        return self._motion(self.cfg.place_s)

    def home(self) -> Motion:
        self._fault_here("reset")
        return self._motion(self.cfg.home_s)

    def push(self, target: PushTarget) -> Motion:
        """The next push script entry: `moved` changes the frame along the pushed corridor. A press
        push (`target.press`) is scripted the same way: only its outcome is played."""
        outcome = self._push_entries[self._push_next % len(self._push_entries)]
        self._push_next += 1
        self._pushed = outcome
        if outcome is PushOutcome.ERROR:
            raise ScriptedFault("scripted error in push")
        if outcome is PushOutcome.TIMEOUT:
            time.sleep(self.cfg.hang_s)
            return self._motion(self.cfg.push_s)
        if outcome is PushOutcome.MOVED:
            self._rgb = self._pushed_frame(target)
        return self._motion(self.cfg.push_s, collided=outcome is PushOutcome.COLLISION)

    def _pushed_frame(self, target: PushTarget) -> np.ndarray:
        """A new colour frame: the current one with every pixel within PUSH_BAND_M (on the table) of
        the pushed segment turned from light to dark or dark to light (by 140 grey levels or more),
        so that a comparison of the frames before and after the push sees the whole corridor change.
        A new array: frames already handed out keep what they showed."""
        cam = self.camera
        (u0, v0, d0), (u1, v1, _) = cam.table_to_pixel(target.x_m, target.y_m, 0.0), cam.table_to_pixel(*target.end, 0.0)
        radius = max(PUSH_BAND_MIN_PX, cam.metres_to_pixels(PUSH_BAND_M, d0))
        side = self.cfg.frame_px
        v, u = np.mgrid[0:side, 0:side].astype(float)
        du, dv = u1 - u0, v1 - v0
        f = np.clip(((u - u0) * du + (v - v0) * dv) / max(du * du + dv * dv, 1e-9), 0.0, 1.0)
        band = np.hypot(u - (u0 + f * du), v - (v0 + f * dv)) <= radius
        rgb = self._rgb.copy()
        light = rgb[..., 0] > 127
        rgb[band & light] = 60
        rgb[band & ~light] = 200
        return rgb

    def truth(self) -> dict:
        out = {"scripted": self.outcome.value, "holding": self._holding}
        if self._pushed is not None:
            out["push"] = self._pushed.value
        return out

    def set_members(self, objects: str) -> list[str]:
        names = []
        for part in objects.split("+"):
            name, _, one = part.partition(":")
            if name not in SCRIPTED_SETS:
                raise ValueError(f"'{part}': the scripted world knows the sets {', '.join(SCRIPTED_SETS)}")
            names += [part] if one else [f"{name}:object{k}" for k in range(1, SCRIPTED_SETS[name] + 1)]
        return names

    # --- used by the scripted gripper
    def grasped(self) -> bool:
        if not self._approached:   # closed at home, before a push: on nothing, and no close fault here
            self._holding = False
            return False
        self._fault_here("close")
        self._holding = self.grasps_object
        return self._holding

    def released(self) -> None:
        self._holding = False

    @property
    def holding(self) -> bool:
        return self._holding


class ScriptedGripperConfig(GripperConfig):
    """`[gripper] type = "scripted"`: a scripted gripper that answers as one real configuration."""

    type: str = "scripted"
    profile: str = "omni4"
    """Which real finger configuration the scripted gripper answers as."""

    @field_validator("profile")
    @classmethod
    def _a_finger_configuration(cls, value: str) -> str:
        try:
            return check_finger_config(value, "profile")
        except ConfigError as exc:
            raise ValueError(str(exc).partition(": ")[2]) from None

    @property
    def config_id(self) -> str:
        return self.profile


class ScriptedGripper(Gripper):
    """Answers as the profile it is given; holds what the scripted world says it grasped."""

    def __init__(self, cfg: GripperConfig, world: ScriptedWorld, name: str):
        # mounted as `rg6` etc. on the scripted world it answers as that profile; as `scripted`, as its own
        scripted = name == "scripted" and isinstance(cfg, ScriptedGripperConfig)
        self.profile = PROFILES[cfg.profile if scripted else "omni4" if name == "scripted" else name]
        self.world = world
        self._closed = False
        self._object_width = 0.05

    def release(self) -> float:
        self._closed = False
        self.world.released()
        return self.profile.stroke_m

    def grip(self, force_n: float) -> Grip:
        self._closed = True
        held = self.world.grasped()
        return Grip(self.width(), self.world.cfg.close_s, held)

    def width(self) -> float:
        if not self._closed:
            return self.profile.stroke_m
        return self._object_width if self.world.holding else self.profile.min_width_m

    def has_object(self) -> bool:
        return self._closed and self.world.holding
