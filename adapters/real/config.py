"""The `[world] type = "real"` section and its device sub-sections: `[world.arm]` (the UR5),
`[world.compute_box]` (the RG6's Compute Box) and `[world.realsense]` (the D435).

Importing this module imports no device library. Poses are in the robot's base frame, metres and
axis-angle radians as ur-rtde takes them ([x, y, z, rx, ry, rz]); the TCP is set on the pendant at
the fingertips' centre.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from adapters.core.config import AdapterConfig, StrictModel

# lists, not tuples: TOML arrays arrive as lists and the sections are strict
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Pose = Annotated[list[float], Field(min_length=6, max_length=6)]
PixelBox = Annotated[list[int], Field(min_length=4, max_length=4)]


class ArmConfig(StrictModel):
    host: str = "192.168.1.10"
    """The UR controller's address (RTDE on port 30004, the dashboard on 29999)."""
    frequency_hz: float = Field(default=-1.0, ge=-1.0, le=500.0)
    """RTDE frequency; -1: the controller's own (125 Hz on a CB3 UR5, 500 Hz on an e-Series)."""
    speed_m_s: float = Field(default=0.25, gt=0, le=1.0)
    """Tool speed limit of the free moves: the simulator's `tool_speed_m_s`, so t_e compares."""
    accel_m_s2: float = Field(default=1.2, gt=0, le=3.0)
    """Tool acceleration limit (the UR's moveL default, the simulator's `tool_accel_m_s2`)."""
    descent_speed_m_s: float = Field(default=0.05, gt=0, le=0.25)
    """Speed of the guarded descent onto the grasp (slow: the force guard stops it within a few mm)."""
    push_speed_m_s: float = Field(default=0.05, gt=0, le=0.25)
    """Speed of a push's guarded linear move along the table: the descent's, at which the force guard
    read every poll stops the arm within a few mm (VPG, Zeng et al. 2018, pushed at a tenth of its
    arm's joint speed, a few cm/s at the tool); the simulator's `push_speed_m_s`."""
    force_guard_n: float = Field(default=40.0, gt=0, le=150.0)
    """TCP force that stops the descent: the simulator's collision stop, far below the UR's
    150 N protective stop so that the arm stops before the safety system does."""
    press_force_n: float = Field(default=15.0, gt=0, le=40.0)
    """TCP force at which a press push's descent (PushTarget.press: press and drag) stops on the
    object's top: a light touch under the force guard, under what dents a can from above or crushes
    a soft toy; the simulator's `press_force_n` (where the drag was measured at 15 N)."""
    press_depth_m: float = Field(default=0.003, ge=0, le=0.02)
    """How far below where the press force was felt the drag then travels (the simulator's
    `press_depth_m`): the fingertips and the object stay loaded against the floor through it."""
    poll_s: float = Field(default=0.008, gt=0, le=0.1)
    """How often a watched move reads the TCP force and kicks the watchdog (one RTDE cycle at 125 Hz)."""
    guard: Literal["auto", "tool_contact", "force"] = "auto"
    """What stops a guarded move (the descent, a push) on contact: `tool_contact`, the controller's own
    contact detection (URScript tool_contact through ur-rtde's startContactDetection; PolyScope 5.4
    or later, an e-Series), with the force guard read here as a second; `force`, the force guard
    alone (a CB3); `auto`: tool_contact where the controller's PolyScope has it, else force."""
    watchdog_hz: float = Field(default=10.0, ge=2.0, le=125.0)
    """The RTDE watchdog (ur-rtde's setWatchdog, its default 10 Hz): the controller stops the program
    when no kick arrives for 1/watchdog_hz s, so a stalled PC cannot let a move run on unwatched."""
    speed_scale: float = Field(default=1.0, gt=0.0, le=1.0)
    """The controller's speed slider (RTDEIOInterface.setSpeedSlider), a fraction: every motion
    runs this much slower than its speed; 0.2 for a first run. t_e then differs from the simulator's."""
    above_m: float = Field(default=0.10, gt=0, le=0.5)
    """The approach comes straight down from this far above the grasp."""
    insertion_m: float = Field(default=0.035, ge=0, le=0.15)
    """How far below the seen top surface the fingertips go (as the simulator's `insertion_m`)."""
    floor_clearance_m: float = Field(default=0.008, ge=0.001, le=0.05)
    """The fingertips never go lower than this above the bin floor."""
    lift_m: float = Field(default=0.10, gt=0, le=0.5)
    home: Pose = [0.45, -0.30, 0.55, math.pi, 0.0, 0.0]
    """Home pose of the TCP: out of the camera's view of the bin, pointing down."""
    place: Pose = [0.10, -0.45, 0.40, math.pi, 0.0, 0.0]
    """Above the place bin, where the fingers open."""
    put_back_min: Vec2 = [0.37, -0.54]
    """`place = back`: the fingers open at a random (x, y) in this rectangle of the pick bin, at the
    place pose's height (the paper's own ranges) ..."""
    put_back_max: Vec2 = [0.71, -0.09]
    workspace_min: Vec3 = [0.05, -0.70, -0.10]
    """No move is ever sent to a TCP position outside this box (base frame, metres). Its floor must lie
    below the bin floor + `floor_clearance_m` (the lowest a grasp goes): the default admits a bin
    whose floor is at the base's height or up to 9 cm below it; set it per cell (docs/real-cell.md)."""
    workspace_max: Vec3 = [0.85, 0.10, 0.70]
    yaw_offset_rad: float = Field(default=0.0, ge=-math.pi, le=math.pi)
    """Rotation about the tool's z from the jaws' closing direction to the TCP's x axis."""
    unlock_after_s: float = Field(default=5.5, ge=5.0, le=60.0)
    """A protective stop can be unlocked only 5 s after it happened (the controller refuses sooner)."""
    reconnect_tries: int = Field(default=3, ge=1, le=20)
    """Reconnects tried when the RTDE link drops, before the call fails."""

    @model_validator(mode="after")
    def _boxes(self) -> "ArmConfig":
        if self.poll_s > 0.5 / self.watchdog_hz:
            raise ValueError(f"poll_s {self.poll_s:g} s must be at most half the watchdog's period "
                             f"(watchdog_hz {self.watchdog_hz:g}: {0.5 / self.watchdog_hz:g} s), or a watched move starves it")
        for lo, hi, name in ((self.workspace_min, self.workspace_max, "workspace"),
                             (self.put_back_min, self.put_back_max, "put_back")):
            if any(a >= b for a, b in zip(lo, hi)):
                raise ValueError(f"{name}_min must be below {name}_max on every axis")
        for name in ("home", "place"):
            if not inside(getattr(self, name)[:3], self.workspace_min, self.workspace_max):
                raise ValueError(f"{name} {list(getattr(self, name)[:3])} lies outside the workspace box")
        return self


def inside(xyz, lo: Vec3, hi: Vec3) -> bool:
    return all(a <= x <= b for x, a, b in zip(xyz, lo, hi))


class ComputeBoxConfig(StrictModel):
    host: str = "192.168.1.1"
    """The Compute Box's address (its default); Modbus TCP takes one connection at a time."""
    port: int = Field(default=502, ge=1, le=65535)
    device_id: int = Field(default=65, ge=1, le=247)
    """Modbus unit id of the gripper: 65 on the quick changer (66 / 67 on a dual changer)."""
    timeout_s: float = Field(default=1.0, gt=0, le=10)
    """Per Modbus request."""
    move_timeout_s: float = Field(default=4.0, gt=0, le=20)
    """Longest a grip or release may keep the gripper busy (a full RG6 stroke takes ~1.5 s)."""
    busy_rise_s: float = Field(default=0.15, gt=0, le=2)
    """How long after a command the busy bit has to show before the command counts as done."""
    poll_s: float = Field(default=0.02, gt=0, le=0.5)
    fingertip_offset_m: dict[str, float] = {"rg6": 0.0, "omni2": 0.010, "omni4": 0.010}
    """Per finger configuration: how much less than the aluminium fingers' width the fingertips
    are apart (soft fingers are thicker than the rigid pads); the RG6 reports the aluminium width."""


class RealSenseConfig(StrictModel):
    serial: str = ""
    """The camera's serial number; empty: the one connected."""
    fps: Literal[6, 15, 30] = 30
    playback: str = ""
    """A `.db3` recording to play instead of a camera (a dry run of the vision side)."""
    repeat_playback: bool = False
    """Play the recording in a loop (a dry run longer than the recording)."""
    timeout_ms: int = Field(default=2000, ge=100, le=30000)
    """Longest wait for a frame."""
    warmup_frames: int = Field(default=30, ge=0, le=300)
    """Frames dropped after a live camera starts, while auto-exposure settles (about 1 s at 30 fps;
    Intel's tuning guide: poor exposure is the first cause of bad depth). A recording plays from
    its first frame."""
    visual_preset: Literal["high_accuracy", "medium_density", "high_density", "default", "hand", "none"] = "high_accuracy"
    """The D400 depth preset (librealsense wiki, "D400 Series Visual Presets"): high_accuracy keeps
    only confident depth, fewer filled pixels, the one it recommends for robots and collision
    avoidance; medium_density or high_density fill more at the price of wrong depth at edges;
    "none" leaves the camera's own. A recording keeps the preset it was recorded with."""
    depth_filters: list[Literal["spatial", "temporal", "hole_filling"]] = ["spatial"]
    """librealsense post-processing on the depth before it is aligned to colour, in the order of
    Intel's white paper "Depth Post-Processing for Intel RealSense D400 Depth Cameras": spatial and
    temporal in the disparity domain, then hole filling. Decimation is left out (the crops and the
    calibration assume the full grid); hole filling is off by default (it invents depth); temporal
    is off by default: it needs a burst of frames per capture (`filter_frames`), which costs about
    four times the spatial filter's time (docs/real-cell.md)."""
    filter_frames: int = Field(default=4, ge=1, le=30)
    """With the temporal filter: frames taken per capture, filtered in turn, the last one kept; the
    filter starts afresh at every capture so no depth from before the last grasp carries over."""

    @model_validator(mode="after")
    def _filters_once(self) -> "RealSenseConfig":
        if len(set(self.depth_filters)) != len(self.depth_filters):
            raise ValueError(f"depth_filters {self.depth_filters}: each filter at most once")
        return self


class RealWorldConfig(AdapterConfig):
    type: Literal["real"] = "real"
    calibration: str = "config/cells/ur5_rg6_d435.calibration.json"
    """The camera-to-robot calibration file (`graspcell calibrate` writes it)."""
    bin_region: PixelBox | None = None
    """Pixels (u0, v0, u1, v1) of the pick bin's floor in the colour frame; None: the whole frame."""
    verify_region: PixelBox = [1040, 500, 1280, 720]
    """Pixels where a held object shows with the tool at home: the verify frame is this crop, grey."""
    seed: int = Field(default=0, ge=0)
    """Seeds the put-back positions."""
    dry_run: bool = False
    """The arm and the gripper check and log every motion (workspace box, speeds, widths, forces)
    and send none: a whole trial runs on the camera's frames with nothing moving."""
    arm: ArmConfig = ArmConfig()
    compute_box: ComputeBoxConfig = ComputeBoxConfig()
    realsense: RealSenseConfig = RealSenseConfig()
