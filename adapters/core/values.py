"""The values one pick cycle exchanges between the world, the gripper, the policy and the controller.

An adapter reports what actually happened (the width the fingers reached, whether the approach was
stopped by force, how long the motion took), never what it was asked to do; the cycle decides on those.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from adapters.core.camera import CameraModel
from adapters.core.profiles import GripperProfile


class Outcome(str, enum.Enum):
    """How one grasp attempt ended; exactly one per attempt."""

    SUCCESS = "success"      # verified holding an object at home
    EMPTY = "empty"          # fingers closed on nothing
    DROPPED = "dropped"      # closed on something, lost it before verify
    COLLISION = "collision"  # the force guard stopped the approach
    TIMEOUT = "timeout"      # an adapter call overran its state's bound during the attempt
    ERROR = "error"          # an adapter call raised during the attempt


class PushOutcome(str, enum.Enum):
    """How one push ended; exactly one per push (a push is not a grasp attempt: it has its own tally)."""

    MOVED = "moved"          # what lay in the pushed corridor moved (the depth there changed)
    NO_MOVE = "no_move"      # the push ran its length and nothing in the corridor moved
    COLLISION = "collision"  # the force guard stopped the descent to the push height or the push itself
    TIMEOUT = "timeout"      # an adapter call overran the push state's bound
    ERROR = "error"          # an adapter call raised during the push


@dataclass(frozen=True)
class ObjectTruth:
    """Simulator ground truth of one object in the pick bin, as the overhead camera would see it
    with perfect segmentation: what an upper-bound policy may know and a real cell never does."""

    name: str
    u: float                 # centre of its visible footprint, pixels
    v: float
    angle: float             # image angle of the footprint's short side (the direction to close in), [0, pi)
    short_m: float           # the visible footprint's extents on the table, metres
    long_m: float
    top_z_m: float           # its highest point above the table
    visible: float           # share of its top-down footprint the camera sees (others lie on the rest), 0-1
    pixels: int              # visible pixels


@dataclass
class Observation:
    """One camera frame with what is needed to turn its pixels into table coordinates."""

    rgb: np.ndarray                    # H x W x 3 uint8
    depth: np.ndarray | None           # H x W float32, metres along the optical axis
    camera: CameraModel
    bin_region: tuple[int, int, int, int] | None = None  # u0, v0, u1, v1: where grasps may go
    frame_id: int = 0
    open_span_px: float | None = None  # outer extent of the mounted gripper's open fingers along the
                                       # closing direction, in pixels at the bin floor; None: unknown
    gripper: GripperProfile | None = None          # the finger configuration mounted when it was taken
    scene: tuple[ObjectTruth, ...] | None = None  # simulator ground truth, only when a policy asks
                                                  # for it (Policy.needs_scene_truth); None otherwise
    true_depth: np.ndarray | None = None          # the simulator's depth of this frame before the camera
                                                  # model (noise, holes), with `scene` only: an oracle's

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def search_region(self) -> tuple[int, int, int, int]:
        """Where grasps may go, as pixel bounds (u0, v0, u1, v1): the bin region, or the whole frame
        when none is known."""
        return self.bin_region or (0, 0, self.width, self.height)

    def depth_at(self, u: float, v: float, default_m: float) -> float:
        if self.depth is None:
            return default_m
        ui = int(np.clip(round(u), 0, self.width - 1))
        vi = int(np.clip(round(v), 0, self.height - 1))
        d = float(self.depth[vi, ui])
        return d if np.isfinite(d) and d > 0 else default_m


@dataclass(frozen=True)
class ToolTarget:
    """Where the tool should close: a point on the table frame and the closing direction's yaw."""

    x_m: float
    y_m: float
    z_m: float       # height of the grasp point above the table (top of what is there)
    yaw_rad: float   # direction in which the jaws close, in [0, pi)
    at_height: bool = False   # z_m is where the fingertips go (a fixed pick height), not a seen top


@dataclass(frozen=True)
class PushTarget:
    """A straight push on the table frame: the closed fingertips go down at (x_m, y_m) to `z_m` above
    the table, travel `length_m` along the table direction `yaw_rad` (radians, [0, 2 pi): the way
    they move, not an axis), rise and go home.

    With `press` (press and drag) the fingertips instead go down onto what lies under the start until
    the upward force passes the world's press force, sink a few mm more (the world's press depth) and
    travel at that height, dragging what they press on by friction; `z_m` is then only the lowest
    they may go (reached without contact: a push along the floor, nothing to drag)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    length_m: float
    press: bool = False

    @property
    def end(self) -> tuple[float, float]:
        """Where the fingertips stop, table frame."""
        return (self.x_m + self.length_m * math.cos(self.yaw_rad), self.y_m + self.length_m * math.sin(self.yaw_rad))


@dataclass(frozen=True)
class Motion:
    """What a motion did: its duration (simulated time in simulation) and whether force stopped it."""

    duration_s: float
    collided: bool = False
    peak_force_n: float = 0.0


@dataclass(frozen=True)
class Grip:
    """What closing the fingers did."""

    width_m: float
    duration_s: float
    has_object: bool
