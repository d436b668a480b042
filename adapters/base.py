"""The World and Gripper interfaces, and the values they exchange with the cycle.

An adapter reports what actually happened (the width the fingers reached, whether the approach
was stopped by force, how long the motion took), never what it was asked to do; the cycle decides
on those reports. Lifecycle: construct (no I/O), `open()`, use, `close()`; both are context managers.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adapters.camera import CameraModel


class Outcome(str, enum.Enum):
    """How one grasp attempt ended; exactly one per attempt."""

    SUCCESS = "success"      # verified holding an object at home
    EMPTY = "empty"          # fingers closed on nothing
    DROPPED = "dropped"      # closed on something, lost it before verify
    COLLISION = "collision"  # the force guard stopped the approach
    TIMEOUT = "timeout"      # an adapter call overran its state's bound during the attempt
    ERROR = "error"          # an adapter call raised during the attempt

    @property
    def is_success(self) -> bool:
        return self is Outcome.SUCCESS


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

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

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


@dataclass
class GripperProfile:
    """The physical facts of one finger configuration."""

    name: str
    fingers: int
    stroke_m: float           # maximum opening between the jaws
    finger_width_m: float     # extent of the finger pads across the closing direction
    min_width_m: float        # width reported when closed on nothing
    soft: bool
    default_force_n: float

    def footprint_px(self, camera: CameraModel, depth_m: float) -> tuple[int, int]:
        """Pixels covered by the open fingertips projected to the image: (along closing, across)."""
        along = camera.metres_to_pixels(self.stroke_m, depth_m)
        across = camera.metres_to_pixels(self.finger_width_m, depth_m)
        return int(round(along)), int(round(across))


class Gripper(ABC):
    """A finger configuration on the gripper; `profile.name` is its finger-config id."""

    profile: GripperProfile

    @property
    def name(self) -> str:
        return self.profile.name

    def open(self) -> None:  # lifecycle hooks; most grippers need none
        pass

    def close(self) -> None:
        pass

    @abstractmethod
    def release(self) -> float:
        """Open the fingers fully; returns the width reached."""

    @abstractmethod
    def grip(self, force_n: float) -> Grip:
        """Close with at most `force_n` until the fingers stop; reports the width reached."""

    @abstractmethod
    def width(self) -> float:
        """The opening the gripper reports now, metres."""

    @abstractmethod
    def has_object(self) -> bool:
        """The gripper's own object signal (a stalled close short of `min_width_m`)."""

    def footprint_px(self, camera: CameraModel, depth_m: float) -> tuple[int, int]:
        return self.profile.footprint_px(camera, depth_m)

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()


class World(ABC):
    """A cell: the bins and objects, the arm that moves the tool, and the camera."""

    #: which grippers this world can mount: "scripted", "pybullet", "real"
    backend: str = ""

    def open(self) -> None:
        pass

    def close(self) -> None:
        pass

    @abstractmethod
    def new_scene(self, seed: int) -> int:
        """Empty the bin and drop a new pile from `seed`; returns the number of objects placed."""

    @abstractmethod
    def capture(self) -> Observation:
        """An RGB(-D) frame of the bin from the overhead camera, tool at home."""

    @abstractmethod
    def verify_frame(self) -> np.ndarray:
        """A small grey image of the region where a held object shows with the tool at home."""

    @abstractmethod
    def objects_left(self) -> int:
        """Objects still in the pick bin (those that left the workspace are not counted)."""

    @abstractmethod
    def mount(self, gripper: Gripper) -> None:
        """Attach a gripper to the tool flange (replacing the one mounted)."""

    @abstractmethod
    def approach(self, target: ToolTarget) -> Motion:
        """Move above the target, then descend to it; stops early when force exceeds the guard."""

    @abstractmethod
    def lift(self) -> Motion:
        """Lift from the grasp and return to the home pose."""

    @abstractmethod
    def place(self, mode: str) -> Motion:
        """Release what is held: `bin` into the place bin, `back` into the pick bin at a random pose."""

    @abstractmethod
    def home(self) -> Motion:
        """Return the tool to home (used by reset and recovery)."""

    def truth(self) -> dict[str, Any] | None:
        """Simulator ground truth of the last attempt; None on a real cell."""
        return None

    def set_members(self, objects: str) -> list[str]:
        """The objects of the set spec `objects` (`ycb_l1+ycb_l2`), each as the spec of that one
        object, `<set>:<name>` (`ycb_l1:tennis_ball`). `[task] objects` accepts such a spec: with
        `num_objects = 1` the scene is that object alone (how `graspcell eval single` asks)."""
        raise NotImplementedError(f"{type(self).__name__} cannot name the objects of a set")

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

