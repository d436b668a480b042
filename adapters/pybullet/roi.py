"""`[camera] render = "roi"`: the overhead frame rendered in layers, only where it serves the data.

Profiled (benchmarks/collect_profile.py, docs/collect.md "Speed and memory"), TinyRenderer's cost in
this cell is not the objects: it is the large static faces (the table's and the pick bin's, each
rasterised over its whole screen box, ~100 ms apiece at 1280x720) and the per-pixel clearing and
copying of the frame (~65 ms for nothing at all). So the frame is made of two layers:

- the empty cell (`EmptyCell`): the table and both bins, alone in a pybullet client of their own,
  rendered once (per light: the D435 draws one per scene) and kept;
- the objects (`ObjectCopies`): visual copies of the pile's bodies in another client of their own,
  their poses copied from the cell's before each frame (the cell's own client is only read: its
  physics cannot change), rendered through the off-centre frustum of the region of interest only
  (render.window_projection).

`LayeredRenderer.overhead` joins them by depth, as TinyRenderer's z-buffer does within one render
(an object's fragment wins where it is nearer than the static cell's; the static faces do not cast
shadows in these renders, TinyRenderer's shadow pass is off, so no layer changes another's light).
Inside the region the frame is the full render's (tests/test_render_roi.py). Outside the region
the frame is the empty cell's: an object overhanging the bin's walls past the region is not drawn
there (nothing else outside moves: what falls out of the bin is swept away). What is not copied:
the tool; it is at home, out of the overhead frame, whenever a frame is taken.
"""

from __future__ import annotations

import cv2
import numpy as np
import pybullet as p

from adapters.core.camera import CameraModel
from adapters.pybullet.bodies import BodyFactory
from adapters.pybullet.render import Renderer, Window


def placed(background: np.ndarray, part: np.ndarray, window: Window) -> np.ndarray:
    """A copy of `background` with `part` in `window`."""
    u0, v0, u1, v1 = window
    out = background.copy()
    out[v0:v1, u0:u1] = part
    return out


def _light_key(light: dict | None):
    return None if light is None else tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                                                   for k, v in light.items()))


class EmptyCell:
    """The static cell — table, pick bin, place bin, nothing else — in a pybullet client of its own,
    built as the cell's (so with the same body ids): what the overhead camera sees without objects.
    Never stepped."""

    def __init__(self, scene, wcfg, texture_dir: str | None = None):
        self.client = p.connect(p.DIRECT)
        self.renderer = Renderer(self.client, wcfg.renderer, wcfg.shadows)
        pick, _ = scene.build_static(self.client)
        if texture_dir is not None:   # the D435's cell: the bin's plastic, as the cell's own bin wears it
            from adapters.pybullet.textures import TextureBank

            TextureBank(self.client, texture_dir).dress_bin(pick)
        self._frames: dict = {}
        self._sensed: tuple[tuple, tuple[np.ndarray, ...]] | None = None

    def frame(self, camera: CameraModel, light: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth, body id) of the whole empty frame under `light`: rendered once per light (the
        last few kept)."""
        key = _light_key(light)
        if key not in self._frames:
            if len(self._frames) >= 4:
                self._frames.pop(next(iter(self._frames)))
            self._frames[key] = self.renderer.overhead(camera, light=light, mask=True)
        return self._frames[key]

    def sensed(self, sensor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth, true depth) of the empty frame through `sensor` (the D435) for its scene:
        rendered and sensed once per scene (its light and draws)."""
        key = (sensor.seed, tuple(sensor.light))
        if self._sensed is None or self._sensed[0] != key:
            self._sensed = (key, sensor.background(self.renderer))
        return self._sensed[1]

    def close(self) -> None:
        p.disconnect(self.client)


class ObjectCopies:
    """Visual copies of the pile's bodies in a pybullet client of their own (never stepped), kept at
    the cell's poses by `sync`."""

    def __init__(self, wcfg, texture_dir: str | None = None):
        self.client = p.connect(p.DIRECT)
        self.renderer = Renderer(self.client, wcfg.renderer, wcfg.shadows)
        self.factory = BodyFactory(self.client, wcfg.object_friction)
        self.copies: dict[int, tuple[int, str]] = {}   # cell body -> (copy, spec name)
        self.textures = None
        if texture_dir is not None:
            from adapters.pybullet.textures import TextureBank

            self.textures = TextureBank(self.client, texture_dir)
        self._dressed: set[int] = set()
        self.to_cell = np.full(1, -1, np.int64)   # copy id -> cell body id (segmentation)

    def sync(self, cell_client: int, objects: dict, dressed: bool) -> None:
        """Copies of `objects` (cell body -> spec) at their poses in `cell_client`, the copies of
        bodies gone removed; with `dressed`, the copies wear the printed looks (the D435's)."""
        for body in [b for b, (_, name) in self.copies.items() if b not in objects or objects[b].name != name]:
            p.removeBody(self.copies.pop(body)[0], physicsClientId=self.client)
        c = self.client
        for body, spec in objects.items():
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cell_client)
            if body not in self.copies:
                copy = self.factory.create(spec, pos, orn)
                self.copies[body] = (copy, spec.name)
                self._dressed.discard(copy)
            copy = self.copies[body][0]
            p.resetBasePositionAndOrientation(copy, pos, orn, physicsClientId=c)
            for j in range(p.getNumJoints(body, physicsClientId=cell_client)):   # user URDFs with joints
                p.resetJointState(copy, j, p.getJointState(body, j, physicsClientId=cell_client)[0], physicsClientId=c)
            if dressed and self.textures is not None and copy not in self._dressed:
                self.textures.dress(copy, spec)
                self._dressed.add(copy)
        top = max((cp for cp, _ in self.copies.values()), default=0)
        self.to_cell = np.full(top + 2, -1, np.int64)
        for body, (copy, _) in self.copies.items():
            self.to_cell[copy] = body

    def close(self) -> None:
        p.disconnect(self.client)


class LayeredRenderer:
    """Renderer.overhead's frame from the two layers: the empty cell's frame and the objects'
    window, joined by depth."""

    def __init__(self, empty: EmptyCell, objects: ObjectCopies):
        self.empty = empty
        self.objects = objects

    def overhead(self, camera: CameraModel, light: dict | None = None, mask: bool = False,
                 window: Window | None = None):
        k = camera.intrinsics
        u0, v0, u1, v1 = window if window is not None else (0, 0, k.width, k.height)
        bg_rgb, bg_depth, bg_seg = (a[v0:v1, u0:u1] for a in self.empty.frame(camera, light))
        rgb, depth, *seg = self.objects.renderer.overhead(camera, light=light, mask=mask, window=window, contiguous=True)
        # the z-buffer's test; where no object is drawn the depth is the far plane's (cv2: a tenth of numpy's time)
        nearer = cv2.compare(depth, bg_depth, cv2.CMP_LT)
        out_rgb = bg_rgb.copy()
        cv2.copyTo(rgb, nearer, out_rgb)
        out = (out_rgb, cv2.min(depth, bg_depth))
        if mask:
            ids = self.objects.to_cell[np.clip(seg[0], -1, len(self.objects.to_cell) - 1)]
            out += (np.where(nearer.astype(bool), ids, bg_seg),)
        return out
