"""Rendering the overhead RGB-D frame and the small verify frame.

The overhead frame's projection is built from the D435 intrinsics scaled to [camera] width/height,
so pixels map to the table through the same CameraModel the policies use. Depth is converted from
the OpenGL buffer to metres along the optical axis.

A `window` (u0, v0, u1, v1) renders only those pixels of the overhead frame: the projection is the
full frame's with its window narrowed to that sub-rectangle of the image plane (an off-centre
frustum), so each pixel of the window sees what the same pixel of the full frame sees (TinyRenderer's
cost is per pixel: a window of 55% of the frame costs about 60% of its time, measured). What the
world puts around it: world.py, `[camera] render`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pybullet as p

from adapters.core.camera import CameraModel

NEAR_M, FAR_M = 0.1, 3.0
VERIFY_DISTANCE_M = 0.35
TIP_BAND_M = 0.02   # the scan reaches this far above the fingertips: a ball pulled up into curled soft
                    # fingers shows there; the fingers themselves stay under the 40-px blob size


Window = tuple[int, int, int, int]   # (u0, v0, u1, v1): pixel columns u0..u1-1, rows v0..v1-1


def window_size(camera: CameraModel, window: Window | None) -> tuple[int, int]:
    k = camera.intrinsics
    if window is None:
        return k.width, k.height
    u0, v0, u1, v1 = window
    return u1 - u0, v1 - v0


def window_projection(proj, width: int, height: int, window: Window) -> list[float]:
    """The OpenGL projection (16 floats, column-major, as pybullet gives and takes them) of the
    sub-rectangle `window` of a `width` x `height` frame whose projection is `proj`: the clip
    coordinates' x and y mapped so that the window's edges land on -1 and +1 (image row 0 is NDC
    y = +1), depth untouched; an off-centre frustum through the same pixel centres."""
    u0, v0, u1, v1 = window
    xa, xb = -1 + 2 * u0 / width, -1 + 2 * u1 / width    # the window's edges in the full frame's NDC
    ya, yb = 1 - 2 * v1 / height, 1 - 2 * v0 / height
    narrow = np.eye(4)
    narrow[0, 0], narrow[0, 3] = 2 / (xb - xa), -(xb + xa) / (xb - xa)
    narrow[1, 1], narrow[1, 3] = 2 / (yb - ya), -(yb + ya) / (yb - ya)
    full = np.asarray(proj, dtype=np.float64).reshape(4, 4).T   # column-major -> row-major
    return (narrow @ full).T.ravel().tolist()


class Renderer:
    def __init__(self, client: int, kind: str = "tiny", shadows: bool = False):
        self.client = client
        self.shadows = int(shadows)
        self.renderer = p.ER_TINY_RENDERER
        if kind == "egl":
            import pkgutil

            egl = pkgutil.get_loader("eglRenderer")
            plugin = p.loadPlugin(egl.get_filename() if egl else "", "_eglRendererPlugin", physicsClientId=client)
            if plugin < 0:
                raise RuntimeError("the EGL renderer plugin did not load; use world.renderer = \"tiny\"")
            self.renderer = p.ER_BULLET_HARDWARE_OPENGL

    def _render(self, w: int, h: int, view, proj, light: dict | None = None, mask: bool = False,
                contiguous: bool = False):
        kw = dict(light or {})
        if not mask:
            kw["flags"] = p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = p.getCameraImage(w, h, view, proj, renderer=self.renderer, shadow=self.shadows,
                                                  physicsClientId=self.client, **kw)
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)
        # the camera model wants a contiguous frame: cvtColor copies one ~5x faster than numpy does
        rgb = rgba[:, :, :3] if light is None and not contiguous else cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)
        out = rgb, np.asarray(depth, dtype=np.float32).reshape(h, w)
        if mask:   # the mask comes with the same render at no measurable cost
            seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
            out += (np.where(seg < 0, -1, seg & ((1 << 24) - 1)),)
        return out

    @staticmethod
    def _overhead_matrices(camera: CameraModel, window: Window | None = None):
        k = camera.intrinsics
        pose = camera.pose
        eye = pose[:3, 3]
        view = p.computeViewMatrix(eye.tolist(), (eye + pose[:3, 2]).tolist(), (-pose[:3, 1]).tolist())
        vfov = math.degrees(2 * math.atan(k.height / 2 / k.fy))
        aspect = (k.width * k.fy) / (k.height * k.fx)
        proj = p.computeProjectionMatrixFOV(vfov, aspect, NEAR_M, FAR_M)
        if window is not None:
            proj = window_projection(proj, k.width, k.height, window)
        return view, proj

    def overhead(self, camera: CameraModel, light: dict | None = None, mask: bool = False,
                 window: Window | None = None, contiguous: bool = False):
        """(rgb, depth) of the overhead frame; with `light`, getCameraImage's light keywords; with
        `mask`, also the body id per pixel (-1: nothing); with `window` (u0, v0, u1, v1), only
        those pixels of it (arrays v1 - v0 by u1 - u0); `contiguous`: rgb in an array of its own
        (else, without `light`, a view of the RGBA buffer)."""
        w, h = window_size(camera, window)
        rgb, buf, *seg = self._render(w, h, *self._overhead_matrices(camera, window), light=light, mask=mask,
                                      contiguous=contiguous)
        depth = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * buf)
        return (rgb, depth.astype(np.float32), *seg)

    def segmentation(self, camera: CameraModel, window: Window | None = None) -> np.ndarray:
        """Body id per pixel of the overhead frame (-1: nothing), for ground truth only: rendered
        separately so the ordinary frame keeps skipping the mask; with `window`, only those pixels."""
        w, h = window_size(camera, window)
        view, proj = self._overhead_matrices(camera, window)
        _, _, _, _, seg = p.getCameraImage(w, h, view, proj, renderer=self.renderer, shadow=0,
                                           physicsClientId=self.client)
        seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
        return np.where(seg < 0, -1, seg & ((1 << 24) - 1))   # drop the link index pybullet packs above bit 24

    def upward(self, tip, yaw: float, px: int, view_m: float, below_m: float, scan_px: int = 48) -> np.ndarray:
        """Grey frame of what hangs below the fingertips, seen from under the home pose: an
        orthographic depth scan from `below_m` under the tips to TIP_BAND_M above them (what of the
        fingers shows there stays under the label's blob size: a bending finger only rises). Nothing: white
        (255); something: 0-200, darker nearer the tips. Depth, not colour, so a white ball shows
        as well as a dark one (a D435 gives both). Rays, not TinyRenderer: a small upward render
        sometimes never returned."""
        x, y, z = tip
        c, s = math.cos(yaw), math.sin(yaw)
        n = min(px, scan_px)   # scanned at 2.5 mm and enlarged: a coarser sensor, same millimetres
        grid = (np.arange(n) + 0.5) / n * view_m - view_m / 2
        a, b = np.meshgrid(grid, grid)              # a: along the closing direction, b: across
        xs, ys = x + a * c - b * s, y + a * s + b * c
        starts = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z - below_m)], axis=1)
        ends = starts.copy()
        ends[:, 2] = z + TIP_BAND_M
        out = np.empty(xs.size)
        step = 8000   # rayTestBatch takes at most a little over 16k rays per call
        for i in range(0, len(starts), step):
            # numpy arrays as they are: the same rays and hits as their .tolist(), in under half the time (measured)
            hits = p.rayTestBatch(starts[i:i + step], ends[i:i + step], physicsClientId=self.client)
            out[i:i + step] = [200.0 * h[2] if h[0] >= 0 else 255.0 for h in hits]
        frame = out.astype(np.uint8).reshape(n, n)
        idx = (np.arange(px) * n) // px
        return frame[np.ix_(idx, idx)]
