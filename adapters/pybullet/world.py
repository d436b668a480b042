"""The simulated cell: table, white pick bin, blue place bin, overhead D435-like camera, a floating
tool that carries the mounted gripper, and a seeded pile of objects.

`PybulletWorld` is the World adapter and composes three parts with one job each: the scene (scene.py:
the bins and the objects in them), the tool (tool.py: the mounted gripper and its motions, the arm's
execution error) and the cameras (render.py, through the CameraModel the policies use; with
`[camera] model = "d435"` the overhead frame passes through the simulated D435, camera_model.py).

With `[camera] render = "roi"` (the default) a capture renders only the objects and only in the
region of interest — the bin's floor (`bin_region`, all the policies look at) with `[camera]
roi_margin_px` around it (every dataset crop lies inside) and the bin's walls — and joins them by
depth with the empty cell's frame, rendered once (roi.py: why, and what differs). Inside the region
the frame is the full render's; `render = "full"` renders the whole frame every capture.

    world = PybulletWorld(cfg.world, cfg.context); world.open(); world.mount(gripper); world.new_scene(seed=3)
"""

from __future__ import annotations

import math
import shutil
import tempfile
from typing import Any

import numpy as np
import pybullet as p

from adapters.base import Gripper, NamedObjects, Pusher, SceneOracle, World
from adapters.core.camera import CameraModel, Intrinsics, overhead_pose
from adapters.core.config import CellContext
from adapters.core.values import Motion, ObjectTruth, Observation, PushTarget, ToolTarget
from adapters.pybullet.config import PybulletWorldConfig
from adapters.pybullet.objects import ObjectSpec, resolve_set, set_members
from adapters.pybullet.render import Renderer, Window
from adapters.pybullet.roi import EmptyCell, LayeredRenderer, ObjectCopies, placed
from adapters.pybullet.scene import Scene
from adapters.pybullet.scene_truth import scene_truth
from adapters.pybullet.tool import Tool

WALL_CLEARANCE_M = 0.015          # least kept between an open finger and a bin wall
WALL_CLEARANCE_SIGMAS = 1.5       # ... or this many standard deviations of the arm's position error
ROI_GRID = 4                      # the region's corners lie on multiples of this: the D435's shadow and
                                  # depth-noise grids (camera_model.py), so its draws land on the same pixels
REFERENCE_WIDTH = 1280            # [camera] roi_margin_px is in pixels at this frame width


class PybulletWorld(World, SceneOracle, NamedObjects, Pusher):
    backend = "pybullet"

    def __init__(self, cfg: PybulletWorldConfig, context: CellContext):
        self.wcfg = cfg
        self.specs: list[ObjectSpec] = resolve_set(context.objects)  # a bad path fails here, before pybullet
        self.num_objects = context.num_objects
        cam = context.camera
        self.camera = CameraModel(Intrinsics.d435().scaled(cam.width, cam.height), overhead_pose(cam.height_m))
        self.camera_kind = cam.model
        self.sensor = None                    # the simulated D435 (camera_model.py) when [camera] model = "d435"
        self._true_depth: np.ndarray | None = None   # the last capture's depth before the sensor model
        self._texture_dir: str | None = None
        self.client: int | None = None
        self.scene = Scene(self.wcfg, self.step)
        self.tool = Tool(self.wcfg, self.scene)
        self.render = cam.render
        self.roi_margin_px = cam.roi_margin_px
        self.window: Window | None = None      # the pixels a capture renders (render = "roi"); None: all
        self._empty: EmptyCell | None = None
        self._copies: ObjectCopies | None = None
        self._layers: LayeredRenderer | None = None
        self._frame = 0
        self._truth: dict[str, Any] = {}

    @property
    def gripper(self) -> Gripper | None:
        return self.tool.gripper

    @property
    def steps(self) -> int:
        """Physics steps taken so far."""
        return self.tool.steps

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self.client is not None:
            return
        w = self.wcfg
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.renderer = Renderer(c, w.renderer, w.shadows)   # EGL must load before any body exists
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=w.time_step_s, numSolverIterations=w.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        self.scene.build(c)
        self.tool.client = c
        if self.camera_kind == "d435":
            from adapters.pybullet.camera_model import D435Sensor

            self._texture_dir = tempfile.mkdtemp(prefix="graspcell-textures-")
            self.sensor = D435Sensor(self.camera, c, self._texture_dir)
        if self.render == "roi":
            self.window = self.roi_window()
            if self.window is not None:
                self._empty = EmptyCell(self.scene, w, self._texture_dir)
                self._copies = ObjectCopies(w, self._texture_dir)
                self._layers = LayeredRenderer(self._empty, self._copies)

    def close(self) -> None:
        if self.client is not None:
            p.disconnect(self.client)
            self.client = None
            self.tool.bodies.clear()
            self.scene.objects.clear()
            self.sensor = None
        if self._empty is not None:
            self._empty.close()
            self._copies.close()
            self._empty = self._copies = self._layers = None
            self.window = None
        if self._texture_dir is not None:
            shutil.rmtree(self._texture_dir, ignore_errors=True)
            self._texture_dir = None

    def mount(self, gripper: Gripper) -> None:
        if self.client is None:
            self.open()
        self.tool.mount(gripper)

    def step(self, n: int = 1) -> None:
        self.tool.step(n)

    # ------------------------------------------------------------ scenes
    def new_scene(self, seed: int) -> int:
        self.tool.reseed(seed)
        self.scene.populate(seed, self.specs, self.num_objects)
        self.scene.sweep(self.tool.held)
        if self.sensor is not None:
            self.sensor.new_scene(seed)
        self._truth = {}
        return self.objects_left()

    def objects_left(self) -> int:
        return self.scene.objects_left(self.tool.held)

    # ------------------------------------------------------------ camera
    def capture(self) -> Observation:
        win = self.window
        renderer = self.renderer
        if win is not None:   # the objects' layer (roi.py)
            self._copies.sync(self.client, self.scene.objects, dressed=self.sensor is not None)
            renderer = self._layers
        if self.sensor is None:
            rgb, depth = renderer.overhead(self.camera, window=win)
            if win is not None:
                around = self._empty.frame(self.camera)
                rgb, depth = placed(around[0], rgb, win), placed(around[1], depth, win)
            self._true_depth = depth
        else:
            if win is None:
                self.sensor.dress(self.scene.objects, self.scene.pick_bin)
            rgb, depth = self.sensor.capture(renderer, self.scene.objects, win)
            true_depth = self.sensor.true_depth
            if win is not None:
                around = self._empty.sensed(self.sensor)
                rgb, depth, true_depth = (placed(a, b, win) for a, b in zip(around, (rgb, depth, true_depth)))
            self._true_depth = true_depth
        self._frame += 1
        return Observation(rgb, depth, self.camera, self.bin_region(), self._frame, self._open_span_px(),
                           gripper=self.gripper.profile if self.gripper is not None else None)

    def roi_window(self) -> Window | None:
        """What `render = "roi"` renders: the bin region with [camera] roi_margin_px (scaled to the
        frame's width) around it and the whole bin, its corners on ROI_GRID, clipped to the frame;
        None when that is the whole frame."""
        k = self.camera.intrinsics
        m = int(math.ceil(self.roi_margin_px * k.width / REFERENCE_WIDTH))
        r, b = self.bin_region(), self.scene.bin_outline(self.camera)
        u0, v0 = min(r[0] - m, b[0]), min(r[1] - m, b[1])
        u1, v1 = max(r[2] + m, b[2]), max(r[3] + m, b[3])
        g = ROI_GRID
        u0, v0 = max(0, u0 // g * g), max(0, v0 // g * g)
        u1, v1 = min(k.width, -(-u1 // g) * g), min(k.height, -(-v1 // g) * g)
        if (u0, v0, u1, v1) == (0, 0, k.width, k.height):
            return None
        return u0, v0, u1, v1

    def _open_span_px(self) -> float | None:
        """The open fingers' outer extent along the closing direction, in pixels at the bin floor."""
        if self.gripper is None:
            return None
        clearance = max(WALL_CLEARANCE_M, WALL_CLEARANCE_SIGMAS * self.wcfg.execution_error_m)
        span_m = self.gripper.profile.stroke_m + 2 * (self.gripper.geom.thickness + clearance)
        return self.camera.metres_to_pixels(span_m, self.camera.pose[2, 3])

    def bin_region(self) -> tuple[int, int, int, int]:
        """The pixels of the pick bin's floor, a little inside its walls (Scene.bin_region)."""
        return self.scene.bin_region(self.camera)

    def verify_frame(self) -> np.ndarray:
        """What hangs below the fingertips, scanned from under the home pose looking up (the
        home-pose view of the paper's cell). The tool is at home whenever this is called."""
        w = self.wcfg
        return self.renderer.upward(self.tool.home_tip(), self.tool.yaw, w.verify_px, w.verify_view_m, 0.25)

    # ------------------------------------------------------------ motions
    def approach(self, target: ToolTarget) -> Motion:
        self._truth = {}
        motion, self._truth = self.tool.approach(target)
        return motion

    def lift(self) -> Motion:
        motion, self._truth = self.tool.lift()
        return motion

    def push(self, target: PushTarget) -> Motion:
        """The straight push with the fingers as the cycle left them (closed), force-guarded; its
        ground truth (what moved, how far, what left the bin, where it stopped) is `truth()`'s."""
        self._truth = {}
        motion, self._truth = self.tool.push(target)
        return motion

    def release_held(self) -> None:
        """Open the fingers where the tool is and let what falls come to rest."""
        self.tool.release_held()

    def place(self, mode: str) -> Motion:
        return self.tool.place(mode)

    def home(self) -> Motion:
        return self.tool.home()

    def truth(self) -> dict[str, Any]:
        out = dict(self._truth)
        out.setdefault("holding", False)
        out["objects_left"] = self.objects_left()
        out["left_workspace"] = list(self.scene.left_workspace)
        if self.sensor is not None:
            out["camera"] = self.sensor.record()   # what the simulated D435 drew for this scene
        return out

    def set_members(self, objects: str) -> list[str]:
        return set_members(objects)

    def scene_truth(self) -> tuple[ObjectTruth, ...]:
        return scene_truth(self.scene.objects, self.segmentation(), self.camera, self.client)

    def segmentation(self) -> np.ndarray:
        """Body id per pixel of the overhead frame (-1: nothing), for ground truth. With `render =
        "roi"` from the layers as the frame is (roi.py), unless an object reaches the rendered
        window's edge inside the frame: what of it lies past the edge counts in its truth (its
        centre, its sides, how much shows), so then the whole frame is rendered."""
        win = self.window
        if win is None:
            return self.renderer.segmentation(self.camera)
        self._copies.sync(self.client, self.scene.objects, dressed=False)
        _, _, part = self._layers.overhead(self.camera, mask=True, window=win)
        k = self.camera.intrinsics
        u0, v0, u1, v1 = win
        edges = [part[:, 0] if u0 > 0 else None, part[:, -1] if u1 < k.width else None,
                 part[0, :] if v0 > 0 else None, part[-1, :] if v1 < k.height else None]
        objects = np.fromiter(self.scene.objects, np.int64, len(self.scene.objects))
        if any(e is not None and np.isin(e, objects).any() for e in edges):
            return self.renderer.segmentation(self.camera)
        return placed(self._empty.frame(self.camera)[2], part, win)

    def true_depth(self) -> np.ndarray | None:
        return self._true_depth

    # ------------------------------------------------------------ for tests and tools
    def object_names(self) -> list[str]:
        return self.scene.object_names()

    def poses(self) -> list[tuple[float, ...]]:
        return self.scene.poses()

    def place_object(self, spec: ObjectSpec, xy=(0.0, 0.0), yaw: float = 0.0, roll: float = 0.0) -> int:
        """Put one object at rest in the bin (single-object tests; `roll`: Scene.place_object)."""
        return self.scene.place_object(spec, xy, yaw, roll)
