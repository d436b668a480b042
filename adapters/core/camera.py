"""Pinhole camera model: pixels <-> table coordinates through intrinsics, depth and the camera pose.

Conventions (used everywhere):
- image pixels (u, v): u to the right, v down, origin at the top-left pixel's centre;
- the table frame: x, y on the table plane, z up, metres;
- the camera frame: x right, y down, z along the optical axis (OpenCV convention);
- an angle in the image is measured from the +u axis towards +v (clockwise on screen), radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# RealSense D435 colour sensor at 1280x720 (HFOV 69.4 deg, VFOV 42.5 deg).
D435_WIDTH, D435_HEIGHT = 1280, 720
D435_FX = D435_FY = 924.0


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def d435(cls) -> "Intrinsics":
        return cls(D435_WIDTH, D435_HEIGHT, D435_FX, D435_FY, (D435_WIDTH - 1) / 2, (D435_HEIGHT - 1) / 2)

    def scaled(self, width: int, height: int) -> "Intrinsics":
        """The same lens rendered at another resolution (pixel centres stay aligned)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width, height, self.fx * sx, self.fy * sy,
            (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
        )

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=float)


def overhead_pose(height_m: float, x_m: float = 0.0, y_m: float = 0.0) -> np.ndarray:
    """Camera-to-table transform of a camera `height_m` above (x, y) looking straight down,
    its image +u along table +x and +v along table -y."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [x_m, y_m, height_m]
    return pose


@dataclass(frozen=True)
class CameraModel:
    intrinsics: Intrinsics
    pose: np.ndarray = field(default_factory=lambda: overhead_pose(1.0))  # camera -> table, 4x4

    def pixel_to_table(self, u: float, v: float, depth_m: float) -> tuple[float, float, float]:
        """Table point seen at pixel (u, v), `depth_m` along the optical axis."""
        k = self.intrinsics
        p_cam = np.array([(u - k.cx) / k.fx * depth_m, (v - k.cy) / k.fy * depth_m, depth_m, 1.0])
        x, y, z, _ = self.pose @ p_cam
        return float(x), float(y), float(z)

    def table_to_pixel(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """Pixel (u, v) of a table point and its depth along the optical axis."""
        k = self.intrinsics
        p_cam = np.linalg.inv(self.pose) @ np.array([x, y, z, 1.0])
        depth = p_cam[2]
        return float(k.fx * p_cam[0] / depth + k.cx), float(k.fy * p_cam[1] / depth + k.cy), float(depth)

    def image_angle_to_yaw(self, angle_rad: float) -> float:
        """Table yaw of a direction drawn at `angle_rad` in the image, folded to [0, pi) (an axis)."""
        return self.image_direction_to_yaw(angle_rad) % math.pi

    def image_direction_to_yaw(self, angle_rad: float) -> float:
        """Table yaw, in [0, 2 pi), of the way an arrow drawn at `angle_rad` in the image points."""
        r = self.pose[:3, :3]
        d = r @ np.array([math.cos(angle_rad), math.sin(angle_rad), 0.0])
        return math.atan2(d[1], d[0]) % (2 * math.pi)

    def yaw_to_image_angle(self, yaw_rad: float) -> float:
        r = self.pose[:3, :3].T
        d = r @ np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
        return math.atan2(d[1], d[0]) % math.pi

    def metres_to_pixels(self, length_m: float, depth_m: float) -> float:
        """How many pixels a length on a plane `depth_m` from the camera spans (along u)."""
        return length_m * self.intrinsics.fx / depth_m
