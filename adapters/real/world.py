"""The real cell: the UR5 (ur5.py), the RG6's Compute Box (rg6_modbus.py, driven by the mounted
finger configuration, gripper.py) and the D435 (realsense.py), joined by the calibration file.

    [world]
    type = "real"
    calibration = "config/cells/ur5_rg6_d435.calibration.json"

The table frame here is the robot's base frame lowered to the bin floor (calibration.py), so a
ToolTarget's z is a height above the floor as everywhere else and the arm adds the table's height.
Opening connects the arm first, then the Compute Box, then the camera, then reads the calibration;
whichever fails ends the open with one line naming its address or file, and what was opened is
closed again.

A real bin is filled by a person, so `new_scene` counts the `[task] num_objects` placed and the
count goes down with every object put in the place bin that the gripper felt; it is what ends a
trial with `bin_clear`.
"""

from __future__ import annotations

import random

import cv2
import numpy as np

from adapters.base import Gripper, Pusher, World
from adapters.core.camera import CameraModel
from adapters.core.config import CellContext
from adapters.core.errors import AdapterError, ConfigError
from adapters.core.motion import push_jaw_yaw
from adapters.core.values import Motion, Observation, PushTarget, ToolTarget
from adapters.real.calibration import Calibration, load_calibration
from adapters.real.config import RealWorldConfig
from adapters.real.realsense import RealSenseCamera
from adapters.real.rg6_modbus import RG6Driver
from adapters.real.ur5 import UR5Arm, tool_rotvec

VERIFY_PX = 128


class RealWorld(World, Pusher):
    backend = "real"

    def __init__(self, cfg: RealWorldConfig, context: CellContext, arm: UR5Arm | None = None,
                 rg6: RG6Driver | None = None, camera: RealSenseCamera | None = None):
        self.cfg = cfg
        self.num_objects = context.num_objects
        self.arm = arm or UR5Arm(cfg.arm)
        self.rg6 = rg6 or RG6Driver(cfg.compute_box)
        self.camera = camera or RealSenseCamera(cfg.realsense, context.camera.width, context.camera.height)
        self.calibration: Calibration | None = None
        self.gripper: Gripper | None = None
        self._left = 0
        self._frame = 0
        self._rng = random.Random(cfg.seed)
        self._opened: list = []

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self._opened:
            return
        self.arm.dry_run = self.rg6.dry_run = self.cfg.dry_run
        try:
            for device, connect in ((self.arm, self.arm.open), (self.rg6, self.rg6.connect), (self.camera, self.camera.open)):
                connect()
                self._opened.append(device)
            # after connecting (nothing moves yet), so that a cell without its calibration still
            # tells first which device it cannot reach
            self.calibration = load_calibration(self.cfg.calibration)
            self._check_floor_reachable()
        except BaseException:
            self.close()
            raise

    def _check_floor_reachable(self) -> None:
        """ConfigError when the workspace box's floor lies above the lowest grasp (the bin floor plus
        the floor clearance): every grasp near the floor would be refused, one by one, at run time."""
        a = self.cfg.arm
        lowest = self._base_z(a.floor_clearance_m)
        if lowest < a.workspace_min[2]:
            raise ConfigError(f"world.arm.workspace_min: z = {a.workspace_min[2]:g} m lies above the lowest grasp "
                              f"(the bin floor at z = {self.calibration.table_z_m:g} m in {self.cfg.calibration}, plus "
                              f"floor_clearance_m {a.floor_clearance_m:g}): allowed: z <= {lowest:.3f} "
                              "(docs/real-cell.md, the workspace box)")

    def close(self) -> None:
        while self._opened:
            self._opened.pop().close()

    def mount(self, gripper: Gripper) -> None:
        self.gripper = gripper

    # ------------------------------------------------------------ the bin
    def new_scene(self, seed: int) -> int:
        self._rng = random.Random(self.cfg.seed + seed)
        self._left = self.num_objects
        return self._left

    def objects_left(self) -> int:
        return self._left

    # ------------------------------------------------------------ the camera
    def camera_model(self) -> CameraModel:
        if self.calibration is None or self.camera.intrinsics is None:
            raise AdapterError("real world: not open")
        return CameraModel(self.camera.intrinsics, self.calibration.camera_to_table())

    def capture(self) -> Observation:
        rgb, depth = self.camera.frame()
        self._frame += 1
        profile = self.gripper.profile if self.gripper is not None else None
        return Observation(rgb, depth, self.camera_model(), self._bin_region(rgb), self._frame, gripper=profile)

    def _bin_region(self, rgb: np.ndarray) -> tuple[int, int, int, int] | None:
        if self.cfg.bin_region is None:
            return None
        u0, v0, u1, v1 = self.cfg.bin_region
        return (u0, v0, min(u1, rgb.shape[1]), min(v1, rgb.shape[0]))

    def verify_frame(self) -> np.ndarray:
        """The grey crop of the colour frame where a held object shows with the tool at home."""
        rgb, _ = self.camera.frame()
        u0, v0, u1, v1 = self.cfg.verify_region
        crop = cv2.cvtColor(np.ascontiguousarray(rgb[v0:v1, u0:u1]), cv2.COLOR_RGB2GRAY)
        if crop.size == 0:
            raise AdapterError(f"world.verify_region {self.cfg.verify_region} lies outside the "
                               f"{rgb.shape[1]}x{rgb.shape[0]} frame")
        return cv2.resize(crop, (VERIFY_PX, VERIFY_PX), interpolation=cv2.INTER_AREA)

    # ------------------------------------------------------------ motions
    def _base_z(self, table_z: float) -> float:
        return table_z + (self.calibration.table_z_m if self.calibration else 0.0)

    def approach(self, target: ToolTarget) -> Motion:
        a = self.cfg.arm
        below = 0.0 if target.at_height else a.insertion_m
        tip_z = self._base_z(max(target.z_m - below, a.floor_clearance_m))
        rot = tool_rotvec(target.yaw_rad + a.yaw_offset_rad)
        grasp = [target.x_m, target.y_m, tip_z, *rot]
        above = [target.x_m, target.y_m, tip_z + a.above_m, *rot]
        self.arm.check_workspace(grasp)      # both refused before the arm moves at all
        self.arm.check_workspace(above)
        t = self.arm.move(above)
        descent = self.arm.descend(grasp)
        return Motion(t + descent.duration_s, descent.collided, descent.peak_force_n)

    def push(self, target: PushTarget) -> Motion:
        """Above the start at `above_m`, the guarded descent to the push height, the guarded linear
        move along the direction for the length at `push_speed_m_s` (both stop where the force guard
        or the controller's contact detection stops them), then straight up and home (`home`: a
        protective stop on the way is cleared first). The jaws close across the push
        (push_jaw_yaw) with the fingers as the cycle left them (closed). A push whose start or end,
        at the push height or above it, lies outside the workspace box is refused before the arm
        moves at all. A press push (`target.press`) presses and drags instead (`_press`)."""
        a = self.cfg.arm
        z = self._base_z(max(target.z_m, a.floor_clearance_m))
        rot = tool_rotvec(push_jaw_yaw(target.yaw_rad) + a.yaw_offset_rad)
        ex, ey = target.end
        start = [target.x_m, target.y_m, z, *rot]
        end = [ex, ey, z, *rot]
        above = [target.x_m, target.y_m, z + a.above_m, *rot]
        for pose in (start, end, above, [ex, ey, z + a.above_m, *rot]):
            self.arm.check_workspace(pose)
        t = self.arm.move(above)
        if target.press:
            return self._press(target, start, end, t)
        descent = self.arm.descend(start)
        t += descent.duration_s
        peak = descent.peak_force_n
        collided = descent.collided
        if not collided:
            stroke = self.arm.guarded_move(end, a.push_speed_m_s, "push")
            t += stroke.duration_s
            peak = max(peak, stroke.peak_force_n)
            collided = stroke.collided
        return Motion(t + self.home().duration_s, collided, peak)

    def _press(self, target: PushTarget, start: list[float], end: list[float], t: float) -> Motion:
        """A press and drag from above its start: the guarded descent toward the floor clearance
        (`start`) stopped at `press_force_n` (or by the controller's contact detection), `press_depth_m`
        lower, then the guarded linear move to above `end` at that height under the force guard
        alone (both start in contact), then up and home. The floor clearance reached without contact
        leaves a push along the floor; a protective stop on the way is a collision. Each guarded move
        zeroes the force sensor first, so the sink's and the drag's guard, zeroed in contact, watches
        what they add to the press (a drag that jams against a wall), not the press itself."""
        a = self.cfg.arm
        descent = self.arm.guarded_move(start, a.descent_speed_m_s, "press", force_n=a.press_force_n)
        t += descent.duration_s
        peak = descent.peak_force_n
        if descent.collided and self.arm.stop_state() is not None:
            return Motion(t + self.home().duration_s, True, peak)
        z = start[2]
        if descent.collided:                  # on the object's top: sink into it a little
            z = max(start[2], self.arm.tcp_pose()[2] - a.press_depth_m)
            sink = self.arm.guarded_move([*start[:2], z, *start[3:]], a.push_speed_m_s, "press", contact=False)
            t += sink.duration_s
            peak = max(peak, sink.peak_force_n)
            if sink.collided:
                return Motion(t + self.home().duration_s, True, peak)
        stroke = self.arm.guarded_move([*end[:2], z, *end[3:]], a.push_speed_m_s, "push", contact=False)
        peak = max(peak, stroke.peak_force_n)
        return Motion(t + stroke.duration_s + self.home().duration_s, stroke.collided, peak)

    def lift(self) -> Motion:
        pose = self.arm.tcp_pose()
        pose[2] += self.cfg.arm.lift_m
        return Motion(self.arm.move(pose) + self.arm.move(self.cfg.arm.home))

    def place(self, mode: str) -> Motion:
        a = self.cfg.arm
        if mode == "bin":
            pose = list(a.place)
        elif mode == "back":
            pose = [self._rng.uniform(a.put_back_min[0], a.put_back_max[0]),
                    self._rng.uniform(a.put_back_min[1], a.put_back_max[1]), *a.place[2:]]
        else:
            raise AdapterError(f"place mode '{mode}'; allowed: bin, back")
        held = self.gripper is not None and self.gripper.has_object()
        t = self.arm.move(pose)
        if self.gripper is not None:
            self.gripper.release()
        if mode == "bin" and held and self._left > 0:
            self._left -= 1
        return Motion(t + self.arm.move(a.home))

    def home(self) -> Motion:
        """Back home from wherever the arm is, after clearing a protective stop (reset and recovery)."""
        self.arm.recover()
        pose = self.arm.tcp_pose()
        if pose[2] < self.cfg.arm.home[2]:    # straight up first: never drag the fingers through the pile
            pose[2] = self.cfg.arm.home[2]
            t = self.arm.move(pose) if self._in_workspace(pose) else 0.0
        else:
            t = 0.0
        return Motion(t + self.arm.move(self.cfg.arm.home))

    def _in_workspace(self, pose) -> bool:
        try:
            self.arm.check_workspace(pose)
        except AdapterError:
            return False
        return True
