"""The World and Gripper interfaces, and the values they exchange with the cycle.

An adapter reports what actually happened (the width the fingers reached, whether the approach
was stopped by force, how long the motion took), never what it was asked to do; the cycle decides
on those reports. Lifecycle: construct (no I/O), `open()`, use, `close()`; both are context managers.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from adapters.core.camera import CameraModel
from adapters.core.profiles import GripperProfile
from adapters.core.values import Grip, Motion, ObjectTruth, Observation, ToolTarget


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

    #: whether `scene_truth` answers (simulators); a policy that needs it is refused elsewhere
    gives_scene_truth: bool = False

    def scene_truth(self) -> tuple[ObjectTruth, ...]:
        """Ground truth of every object in the pick bin as the camera sees it now (simulators only)."""
        raise NotImplementedError(f"{type(self).__name__} has no ground truth of its scene")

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

