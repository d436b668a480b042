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
from adapters.core.values import Grip, Motion, ObjectTruth, Observation, PushTarget, ToolTarget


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


class Camera(ABC):
    """The overhead camera (tool at home)."""

    @abstractmethod
    def capture(self) -> Observation:
        """An RGB(-D) frame of the bin from the overhead camera, tool at home."""

    @abstractmethod
    def verify_frame(self) -> np.ndarray:
        """A small grey image of the region where a held object shows with the tool at home."""


class Arm(ABC):
    """The arm that carries the mounted gripper."""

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


class World(Arm, Camera):
    """A cell: the bins and objects, the arm that moves the tool, and the camera. What a world can do
    beyond that it says by type: `Oracle` (a simulator's ground truth of each attempt), `SceneOracle`
    (of the whole scene, which the `truth` policy reads), `NamedObjects` (one named object alone in
    the bin, which `eval single` needs), `Pusher` (a push with the closed fingers, `[policy] push`)."""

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
    def objects_left(self) -> int:
        """Objects still in the pick bin (those that left the workspace are not counted)."""

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()


class Oracle(ABC):
    """A simulated world's knowledge of what really happened: none on a real cell."""

    @abstractmethod
    def truth(self) -> dict[str, Any]:
        """Ground truth of the last attempt (what the tool holds, what moved), for the records."""


class SceneOracle(Oracle):
    """A simulated world that knows every object of its scene: what the `truth` policy (an upper
    bound for the simulated scenes, never a policy for a real cell) plans from."""

    @abstractmethod
    def scene_truth(self) -> tuple[ObjectTruth, ...]:
        """Ground truth of every object in the pick bin as the camera sees it now."""

    @abstractmethod
    def true_depth(self) -> np.ndarray | None:
        """The depth the simulator rendered for the last capture, before its camera model added the
        sensor's noise and holes (the same array as the frame's depth with an ideal camera)."""


class NamedObjects(ABC):
    """A world that can put one named object of a set alone in the bin."""

    @abstractmethod
    def set_members(self, objects: str) -> list[str]:
        """The objects of the set spec `objects` (`ycb_l1+ycb_l2`), each as the spec of that one
        object, `<set>:<name>` (`ycb_l1:tennis_ball`). `[task] objects` accepts such a spec: with
        `num_objects = 1` the scene is that object alone (how `graspcell eval single` asks)."""


class Pusher(ABC):
    """A world whose arm can push with the closed fingers: what `[policy] push = true` needs."""

    @abstractmethod
    def push(self, target: PushTarget) -> Motion:
        """From home to above the start, the guarded descent to the push height, the straight push
        along `target.yaw_rad` (force-guarded: it stops where the force passes the guard), then up and
        home. `collided` reports a stop by force; the duration is that of the whole motion."""
