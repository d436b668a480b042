"""The simulated D435 (`[camera] model = "d435"`): what the overhead frame looks like through a
RealSense D435 rather than through a perfect camera. The real cell's frames never pass here
(adapters/real does not import this module).

    sensor = D435Sensor(camera, client, texture_dir); sensor.new_scene(seed)
    rgb, depth = sensor.capture(renderer, scene)

Depth (metres along the optical axis, 0 where the sensor returns nothing):
- axial noise at each pixel's distance Z from Intel's RMS formula Z^2 x subpixel / (focal_px x
  baseline), the depth imager's focal at the streamed width (the real adapter streams depth at
  [camera] width x height), drawn on a grid DEPTH_NOISE_GRID times coarser and upsampled
  bicubically (correlated as stereo matching over a window makes it: Dex-Net 2.0's depth noise);
- no return in the band beside every step edge that the right imager cannot see (it sits
  BASELINE_M to the left imager's +x, the reference: the band lies on the far side of an edge, to
  the left in the image, its width focal x baseline x (1/Z_near - 1/Z_far));
- no return on untextured metal facing the camera (the cans' lids: a specular surface mirrors the
  projector's dots away or straight back into saturation, and has no texture of its own to match),
  nor beyond the cell (nothing within range);
- depth in the device's 1 mm units.
Colour:
- a directional light per scene with its shadows (cast from the height field of the clean depth on
  a coarse grid: TinyRenderer's own shadow pass costs +70% of the frame, measured), TinyRenderer's
  own ambient/diffuse split, so a shadowed floor keeps the ambient share of its light;
- per-scene exposure and white-balance residuals (what auto-exposure and auto-white-balance leave);
- shot and read noise of the 1.4 um pixels;
- printed labels on the YCB objects (procedural textures, textures.py) and the bin's own plastic.
Every draw is seeded from the scene seed and the frame's index in the scene: the same scene and
captures give the same frames. Each parameter's source is beside it and in docs/calibration.md.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import cv2
import numpy as np
import pybullet as p

from adapters.core.camera import CameraModel
from adapters.pybullet import textures

# ---- the D435's depth (Intel RealSense D400 series datasheet, rev. 2019, and its depth-tuning paper)
BASELINE_M = 0.050            # stereo baseline, datasheet
DEPTH_HFOV_DEG = 87.0         # depth field of view, datasheet (87 x 58 degrees)
SUBPIXEL = 0.08               # RMS disparity error for a well-textured scene, Intel's tuning white paper
DEPTH_UNIT_M = 0.001          # z16 units at the default depth scale (librealsense: 0.001)
DEPTH_NOISE_GRID = 4          # correlated on a grid 4x coarser, upsampled bicubically (Dex-Net 2.0, Mahler 2017)
FAR_RETURN_M = 2.9            # the renderer's far plane (3 m) less a margin: nothing there, no return
METAL_FACE_MARGIN_M = 0.002   # a lid's pixels: within this of the lid's plane in the body's own frame

# ---- light and colour
# TinyRenderer's own lighting split (its TinyRenderObjectData defaults): a shadowed surface keeps
# the ambient part, loses the diffuse and specular parts
AMBIENT, DIFFUSE, SPECULAR = 0.6, 0.35, 0.05
LIGHT_ELEVATION_DEG = (55.0, 85.0)  # a ceiling light over the cell, from near overhead to 35 deg off it:
                                    # this project's reading of a lab's ceiling, not measured
EXPOSURE_SIGMA = 0.04         # per-scene brightness left by auto-exposure (its target tolerance ~ +-4%):
                              # this project's reading, not measured
WHITE_BALANCE_SIGMA = 0.03    # per-scene red and blue gain residual of auto-white-balance: this
                              # project's reading, not measured
FULL_WELL_E = 4500.0          # electrons at 255 DN: typical of a 1.4 um BSI pixel (the D435's colour
                              # sensor, OV2740, has 1.4 um pixels; its own full well is not published)
READ_NOISE_E = 3.0            # read noise, electrons: typical of such sensors, not the OV2740's own figure
SHADOW_GRID = 4               # shadows are cast on a grid this many times coarser (soft edges ~ a penumbra)
SHADOW_EPS_M = 0.003          # a surface must rise this much above the light's ray to cast a shadow
SHADOW_BLUR_M = 0.008         # penumbra (1 sigma) of a ~0.3 m luminaire 2 m up at a 5 cm tall edge:
                              # 5 cm x 0.15 rad; geometry, not measured
NOISE_PAD = 64                # the cached colour-noise field is this much larger; each frame takes a crop

# objects whose faces along their own z axis are untextured metal (the cans' lids)
METAL_LIDS = {"tomato_soup_can", "potted_meat_can"}


def depth_focal_px(width: int) -> float:
    """The depth imager's focal length in pixels when depth streams `width` pixels wide."""
    return (width / 2) / math.tan(math.radians(DEPTH_HFOV_DEG / 2))


def depth_rms_m(z_m, width: int):
    """Intel's RMS depth error at distance `z_m`: Z^2 x subpixel / (focal_px x baseline)."""
    return np.square(z_m) * SUBPIXEL / (depth_focal_px(width) * BASELINE_M)


def occlusion_band(depth: np.ndarray, fx: float) -> np.ndarray:
    """Pixels the right imager cannot see (it sits BASELINE_M along the left imager's +x): a pixel is
    hidden when a nearer pixel to its right lands at or left of it in the right image. Only the next
    K pixels can hide one, K = focal x baseline x (1/Z_near - 1/Z_far) over the depths that return
    (a pixel farther right lies farther right in the right image too), so a K-wide running minimum
    (cv2.erode) gives what a minimum over the whole row would, at a fraction of its cost."""
    h, w = depth.shape
    fb = np.float32(fx * BASELINE_M)
    xr = np.arange(w, dtype=np.float32)[None, :] - fb / np.maximum(depth, np.float32(1e-3))
    returns = cv2.threshold(depth, FAR_RETURN_M, 0.0, cv2.THRESH_TOZERO_INV)[1]
    near, far = float(max(depth.min(), 1e-3)), cv2.minMaxLoc(returns)[1]
    span = int(math.ceil(float(fb) * (1.0 / near - 1.0 / max(far, near)))) + 1
    # the minimum over the next `span` pixels, [p + 1, p + span]: erode anchored at the left end
    ahead = cv2.erode(xr, np.ones((1, span), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT,
                      borderValue=float(np.finfo(np.float32).max))
    hidden = np.zeros((h, w), bool)
    hidden[:, :-1] = xr[:, :-1] > ahead[:, 1:]
    return hidden


def cast_shadows(depth: np.ndarray, cam_z: float, light: np.ndarray, px_per_m: float) -> np.ndarray:
    """Share of each pixel in shadow (0-1) under a directional light `light` (unit vector towards
    the light, table frame), from the height field of an overhead frame's `depth` seen from
    `cam_z` above the table (image +u is table +x, +v is table -y; beyond FAR_RETURN_M nothing
    casts or receives). Cast on a coarse grid and blurred by SHADOW_BLUR_M: a ceiling luminaire
    is no point, its shadows have a penumbra."""
    g = SHADOW_GRID
    sample = depth[g // 2::g, g // 2::g]
    coarse = np.where(sample < FAR_RETURN_M, np.float32(cam_z) - sample, np.float32(np.nan))
    horiz = math.hypot(light[0], light[1])
    out = np.zeros(coarse.shape, np.float32)
    seen = np.isfinite(coarse)
    if horiz > 1e-6 and seen.any():
        a, b = light[0] / horiz, -light[1] / horiz          # towards the light, in pixels
        step = 1.0 / max(abs(a), abs(b))                     # coarse pixels per march step
        rise = step * g / px_per_m * light[2] / horiz        # the ray climbs this much per step
        span = float(np.nanmax(coarse) - np.nanmin(coarse))
        hh, ww = coarse.shape
        shadow = np.zeros(coarse.shape, bool)
        for i in range(1, int(span / rise) + 2):
            du, dv = int(round(i * step * a)), int(round(i * step * b))
            if abs(du) >= ww or abs(dv) >= hh:
                break
            src = coarse[max(dv, 0):hh + min(dv, 0), max(du, 0):ww + min(du, 0)]
            dst = (slice(max(-dv, 0), hh + min(-dv, 0)), slice(max(-du, 0), ww + min(-du, 0)))
            shadow[dst] |= src > coarse[dst] + (i * rise + SHADOW_EPS_M)
        out[shadow] = 1.0
        sigma = SHADOW_BLUR_M * px_per_m / g
        out = cv2.GaussianBlur(out, (0, 0), sigma)
    return cv2.resize(out, (depth.shape[1], depth.shape[0]), interpolation=cv2.INTER_LINEAR)


class D435Sensor:
    """The overhead D435 of the simulated cell; one per world."""

    def __init__(self, camera: CameraModel, client: int, texture_dir):
        self.camera = camera
        self.client = client
        self.true_depth: np.ndarray | None = None   # the last frame's rendered depth, before noise and holes
        self.textures = textures.TextureBank(client, texture_dir)
        k = camera.intrinsics
        # Sensor noise through one table: the noisy level for each (level, quantile of a unit normal)
        # pair, and per pixel and channel a quantile index drawn once; each frame takes a crop at an
        # offset drawn from its own seed. A float pass per channel cost 4x as much CPU (measured).
        sigma_dn = np.sqrt(READ_NOISE_E ** 2 + np.arange(256) * FULL_WELL_E / 255.0) * 255.0 / FULL_WELL_E
        quantiles = np.array([NormalDist().inv_cdf((q + 0.5) / 256) for q in range(256)])
        noisy = np.arange(256)[:, None] + sigma_dn[:, None] * quantiles[None, :]
        self._noise_lut = np.clip(np.rint(noisy), 0, 255).astype(np.uint8).ravel()
        self._noise = np.random.default_rng(0xD435).integers(
            0, 256, (k.height + NOISE_PAD, k.width + NOISE_PAD, 3), dtype=np.uint16)
        self._norm = None
        self._dressed: dict[int, str] = {}
        self._bin_dressed = False
        self.new_scene(0)

    # ------------------------------------------------------------ per scene
    def new_scene(self, seed: int) -> None:
        """Draw this scene's light, exposure and white balance."""
        self.seed = int(seed)
        rng = np.random.default_rng([self.seed, 0xD435])
        elev = math.radians(rng.uniform(*LIGHT_ELEVATION_DEG))
        azim = rng.uniform(0, 2 * math.pi)
        self.light = np.array([math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)])
        self.exposure = float(math.exp(rng.normal(0, EXPOSURE_SIGMA)))
        r, b = rng.normal(0, WHITE_BALANCE_SIGMA, 2)
        self.gains = np.array([self.exposure * (1 + r), self.exposure, self.exposure * (1 + b)], np.float32)
        levels = np.arange(256, dtype=np.float32)[:, None] * self.gains[None, :]
        self._gain_lut = np.clip(np.rint(levels), 0, 255).astype(np.uint8).reshape(256, 1, 3)
        self._frames = 0
        self._dressed.clear()

    def record(self) -> dict:
        """What this scene's camera drew (recorded beside the scene seed)."""
        return {"model": "d435", "seed": self.seed, "light": [round(float(v), 4) for v in self.light],
                "exposure": round(self.exposure, 4), "gains": [round(float(v), 4) for v in self.gains]}

    def dress(self, bodies: dict, bin_body: int | None = None) -> None:
        """Give each object body its printed look (once per body) and the bin its plastic."""
        if bin_body is not None and not self._bin_dressed:
            self.textures.dress_bin(bin_body)
            self._bin_dressed = True
        for body, spec in bodies.items():
            if self._dressed.get(body) != spec.name:
                self.textures.dress(body, spec)
                self._dressed[body] = spec.name

    # ------------------------------------------------------------ per frame
    def _light(self) -> dict:
        return dict(lightDirection=self.light.tolist(), lightAmbientCoeff=AMBIENT, lightDiffuseCoeff=DIFFUSE,
                    lightSpecularCoeff=SPECULAR)

    def capture(self, renderer, objects: dict, window=None) -> tuple[np.ndarray, np.ndarray]:
        """The frame through the D435; with `window` (u0, v0, u1, v1; u0 and v0 multiples of
        SHADOW_GRID and DEPTH_NOISE_GRID), only those pixels of it, rendered alone
        (render.Renderer.overhead) and given the same draws as the same pixels of the full frame:
        the colour noise's crop and the depth noise's coarse field are the full frame's, the shadows
        are cast on the same grid. What differs lies at the window's edges (a shadow or an occlusion
        band cast from outside it, and the blur's border)."""
        lids = {b: s for b, s in objects.items() if s.name in METAL_LIDS}
        rgb, depth, *seg = renderer.overhead(self.camera, light=self._light(), mask=bool(lids), window=window)
        self.true_depth = depth   # the rendered depth, before the sensor's noise and holes (not written to below)
        rng = np.random.default_rng([self.seed, 1 + self._frames])
        self._frames += 1
        origin = (0, 0) if window is None else (int(window[0]), int(window[1]))
        return self._sense(rgb, depth, seg[0] if seg else None, lids, rng, origin)

    def background(self, renderer) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb, depth, true depth) of the whole frame that `renderer` (the empty cell's: world.py)
        gives under this scene's light, through the sensor with draws of its own (seeded from the
        scene seed): what a windowed capture shows around its window during this scene."""
        rgb, depth = renderer.overhead(self.camera, light=self._light())
        rng = np.random.default_rng([self.seed, 0, 0xB6])
        colour, sensed = self._sense(rgb, depth, None, {}, rng, (0, 0))
        return colour, sensed, depth

    def _sense(self, rgb, depth, seg, lids, rng, origin) -> tuple[np.ndarray, np.ndarray]:
        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)   # passes of a few ms: a second thread spent more CPU than it saved (measured);
                               # the count is restored after, and only speed depends on it
        try:
            return self._colour(rgb, depth, rng, origin), self._depth(depth, seg, lids, rng, origin)
        finally:
            cv2.setNumThreads(threads)

    def _colour(self, rgb: np.ndarray, depth: np.ndarray, rng, origin=(0, 0)) -> np.ndarray:
        cam_z = float(self.camera.pose[2, 3])
        shadow = cast_shadows(depth, cam_z, self.light, self.camera.intrinsics.fx / cam_z)
        lit = AMBIENT + (DIFFUSE + SPECULAR) * max(self.light[2], 0.0)
        # a shadowed surface keeps the ambient share of its light; exposure and white balance by LUT
        keep = cv2.convertScaleAbs(shadow, alpha=-255.0 * (1.0 - AMBIENT / lit), beta=255.0)
        out = cv2.multiply(cv2.LUT(rgb, self._gain_lut), cv2.merge([keep, keep, keep]), scale=1 / 255)
        h, w = rgb.shape[:2]
        dy, dx = rng.integers(0, NOISE_PAD, 2)
        dy, dx = dy + origin[1], dx + origin[0]   # a window takes the full frame's noise at its own pixels
        index = out.astype(np.uint16)
        index <<= 8
        index |= self._noise[dy:dy + h, dx:dx + w]
        return np.take(self._noise_lut, index)

    def _noise_field(self, rng, shape: tuple[int, int], origin: tuple[int, int]) -> np.ndarray:
        """The depth noise (unit variance before _norm) at the `shape` pixels from `origin`: the full
        frame's coarse field is drawn (the same draws whatever the window) and only the part under
        the window, two coarse cells more each side for the bicubic kernel, is upsampled."""
        k = self.camera.intrinsics
        g = DEPTH_NOISE_GRID
        coarse = rng.standard_normal((k.height // g + 2, k.width // g + 2), dtype=np.float32)
        h, w = shape
        if (h, w) == (k.height, k.width):
            return cv2.resize(coarse, (k.width + 2 * g, k.height + 2 * g), interpolation=cv2.INTER_CUBIC)[g:g + h, g:g + w]
        # frame pixel x is pixel x + g of the full upsampling, which samples coarse x at (x + g + 0.5) / g - 0.5
        (u0, v0), pad = origin, 2
        c0, r0 = max(0, u0 // g - pad), max(0, v0 // g - pad)
        c1 = min(coarse.shape[1], (u0 + w) // g + 2 + pad)
        r1 = min(coarse.shape[0], (v0 + h) // g + 2 + pad)
        big = cv2.resize(coarse[r0:r1, c0:c1], ((c1 - c0) * g, (r1 - r0) * g), interpolation=cv2.INTER_CUBIC)
        y, x = v0 + g - r0 * g, u0 + g - c0 * g
        return big[y:y + h, x:x + w]

    def _depth(self, depth: np.ndarray, seg: np.ndarray, objects: dict, rng, origin=(0, 0)) -> np.ndarray:
        k = self.camera.intrinsics
        g = DEPTH_NOISE_GRID
        field = self._noise_field(rng, depth.shape, origin)
        if self._norm is None:   # bicubic upsampling lowers the variance: measured once, restored
            big = cv2.resize(np.random.default_rng(1).standard_normal((256, 256)).astype(np.float32),
                             (256 * g, 256 * g), interpolation=cv2.INTER_CUBIC)
            self._norm = np.float32(1.0 / big[4 * g:-4 * g, 4 * g:-4 * g].std())
        scale = np.float32(SUBPIXEL / (depth_focal_px(k.width) * BASELINE_M) * self._norm / DEPTH_UNIT_M)
        units = depth * np.float32(1 / DEPTH_UNIT_M) + depth * depth * field * scale   # Z + Z^2 x rms/Z^2 x n
        hole = occlusion_band(depth, k.fx) | (depth > FAR_RETURN_M)
        if seg is not None:
            hole |= self._metal_lids(depth, seg, objects, origin)
        units[hole] = 0.0
        return np.rint(units, out=units) * np.float32(DEPTH_UNIT_M)

    def _metal_lids(self, depth: np.ndarray, seg: np.ndarray, objects: dict, origin=(0, 0)) -> np.ndarray:
        """Pixels on the lids of `objects` (those of METAL_LIDS in the scene); `depth` and `seg`
        start at pixel `origin` of the frame."""
        hole = np.zeros(depth.shape, bool)
        cam = self.camera
        k = cam.intrinsics
        for body, spec in objects.items():
            vs, us = np.nonzero(seg == body)
            if not vs.size:
                continue
            z = depth[vs, us]
            fu, fv = us + origin[0], vs + origin[1]
            pts_cam = np.stack([(fu - k.cx) / k.fx * z, (fv - k.cy) / k.fy * z, z, np.ones_like(z)])
            pts = (cam.pose @ pts_cam)[:3]
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            local = rot.T @ (pts - np.array(pos)[:, None])
            half = spec.half_extents()[2]
            lid = np.abs(local[2]) >= half - METAL_FACE_MARGIN_M
            hole[vs[lid], us[lid]] = True
        return hole

