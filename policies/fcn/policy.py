"""The `fcn` policy: one dense pass of the grasp network over the bin region.

    [policy]
    type = "fcn"
    model = "models/rigidsoft.safetensors"   # + models/rigidsoft.json beside it

The region (the bin, widened by half a crop so that grasps at the bin's edge see their surroundings,
mirrored where it runs off the frame) is scaled by input_px / crop_px, so the network sees objects at
the scale of its training crops, and passed through the network once. Output cell (i, j) is the
crop centred on region pixel (offset + stride * (j, i)) / scale; its 18 success probabilities
score 18 grasps there. Grasps are ranked by probability; the runner explores among the top k.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import torch

from adapters.core.config import CellContext
from adapters.core.values import Observation
from adapters.core.errors import ModelFileError
from policies.angles import N_BINS, bins_to_angles
from policies.base import Grasp, Policy, QualityMap, above_floor, open_fingers_inside
from policies.depth_lines import centred_on_object, fits_between_fingers
from policies.fcn.config import FcnPolicyConfig
from policies.config import model_path
from policies.fcn.checkpoint import load_model
from policies.fcn.network import GraspFCN


def set_threads(threads: int | None) -> None:
    torch.set_num_threads(threads or os.cpu_count() or 1)


def padded_region(obs: Observation, use_bin: bool, margin: int) -> tuple[np.ndarray, int, int]:
    """The region's pixels widened by `margin`, mirrored past the frame's edges, and the frame
    coordinates of its top-left pixel."""
    u0, v0, u1, v1 = obs.search_region if use_bin else (0, 0, obs.width, obs.height)
    u0, v0, u1, v1 = u0 - margin, v0 - margin, u1 + margin, v1 + margin
    cu0, cv0, cu1, cv1 = max(u0, 0), max(v0, 0), min(u1, obs.width), min(v1, obs.height)
    img = obs.rgb[cv0:cv1, cu0:cu1]
    pads = (cv0 - v0, v1 - cv1, cu0 - u0, u1 - cu1)
    if any(pads):
        img = cv2.copyMakeBorder(np.ascontiguousarray(img), *pads, borderType=cv2.BORDER_REFLECT_101)
    return img, u0, v0


class FcnPolicy(Policy):
    name = "fcn"

    def __init__(self, cfg: FcnPolicyConfig, context: CellContext):
        self.cfg = cfg
        self.net: GraspFCN | None = None
        self.sidecar: dict = {}

    def load(self) -> None:
        if not self.cfg.model:
            raise ModelFileError(f"policy.model: the {self.cfg.type} policy needs a model file; "
                                 "train one with `graspcell train --data DIR --out MODEL`")
        set_threads(self.cfg.threads)
        self.net, self.sidecar = load_model(model_path(self.cfg.model))
        self._train_crop_px = int(self.sidecar["input"]["crop_px"])
        self._train_width = self.sidecar["input"].get("image_width")
        self._fit(None)

    def _fit(self, obs: Observation | None) -> None:
        """Crop side for this frame: the training crop, scaled when frames are rendered at
        another width than the training frames (the objects' scale in pixels follows)."""
        width = obs.width if obs is not None else None
        crop = self._train_crop_px
        if width and self._train_width and width != self._train_width:
            crop = max(8, round(crop * width / self._train_width))
        self.crop_px = crop
        self.scale = self.net.input_px / crop

    def success_map(self, obs: Observation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(18, H', W') success probabilities and the frame (u, v) of every output cell."""
        if self.net is None:
            self.load()
        self._fit(obs)
        net = self.net
        margin = self.crop_px // 2
        img, u0, v0 = padded_region(obs, self.cfg.region == "bin", margin)
        h, w = img.shape[:2]
        if self.scale != 1.0:
            size = (max(net.input_px, round(w * self.scale)), max(net.input_px, round(h * self.scale)))
            interp = cv2.INTER_AREA if self.scale < 1 else cv2.INTER_LINEAR
            img = cv2.resize(img, size, interpolation=interp)
        x = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]
        with torch.inference_mode():
            probs = net.success_map(x)[0].numpy()
        rows, cols = probs.shape[1:]
        sx, sy = w / img.shape[1], h / img.shape[0]   # frame pixels per network pixel, per axis
        # network pixel q maps back to region pixel (q + 0.5) * s - 0.5
        us = u0 + (net.offset_px + net.stride_px * np.arange(cols) + 0.5) * sx - 0.5
        vs = v0 + (net.offset_px + net.stride_px * np.arange(rows) + 0.5) * sy - 0.5
        return probs, us, vs

    def rank(self, observation: Observation) -> list[Grasp]:
        probs, us, vs = self.success_map(observation)
        self.last_quality = QualityMap(probs, us, vs)
        return fitting(ranked(probs.reshape(N_BINS, -1), *np.meshgrid(us, vs), observation, self.cfg.max_grasps,
                              self.cfg.inside_bin, self.cfg.min_height_m, self.cfg.min_score), observation, self.cfg)


def fitting(grasps: list[Grasp], observation: Observation, cfg) -> list[Grasp]:
    """`grasps`, with `[policy] centre_grasps` each moved to the middle of its object, and with
    `[policy] fit_check` less those whose object does not fit between the open fingers (at the centre it
    then has). After the ranking, on the best `max_grasps` only: both walk the depth along lines
    through each centre (policies/depth_lines.py). Score and order stay the network's."""
    if not (cfg.fit_check or cfg.centre_grasps) or not grasps:
        return grasps
    u, v, a = (np.array([getattr(g, f) for g in grasps]) for f in ("u", "v", "angle"))
    if cfg.centre_grasps:
        u, v = centred_on_object(observation, u, v, a, cfg.fit_insertion_m)
        grasps = [Grasp(float(x), float(y), g.angle, g.score) for g, x, y in zip(grasps, u, v)]
        if cfg.inside_bin and observation.open_span_px is not None and observation.bin_region is not None:
            inside = open_fingers_inside(u, v, a, observation.open_span_px, observation.bin_region)
            grasps, u, v, a = [g for g, k in zip(grasps, inside) if k], u[inside], v[inside], a[inside]
    if not cfg.fit_check:
        return grasps
    keep = fits_between_fingers(observation, u, v, a, cfg.fit_margin_m, cfg.fit_insertion_m)
    return [g for g, k in zip(grasps, keep) if k]


def ranked(scores: np.ndarray, u: np.ndarray, v: np.ndarray, obs: Observation, limit: int,
           inside_bin: bool = False, min_height_m: float | None = None,
           min_score: float | None = None) -> list[Grasp]:
    """The `limit` best grasps from (18, P) scores at P centres, those outside the bin dropped; with
    `inside_bin`, also those whose open fingers would land outside it (policies.base.fingers_in_bin);
    with `min_height_m`, also those centred on bare floor (policies.base.above_floor); with
    `min_score`, also those scored below it."""
    u0, v0, u1, v1 = obs.search_region
    # a crop centred between pixels sits half a pixel off the grid: allow it, then clip to the bin
    inside = (u > u0 - 1) & (u < u1) & (v > v0 - 1) & (v < v1)
    u, v = np.clip(u.ravel(), u0, u1 - 1), np.clip(v.ravel(), v0, v1 - 1)
    keep = np.broadcast_to(inside.ravel()[None, :], scores.shape)
    if min_height_m:
        keep = keep & above_floor(obs, u, v, min_height_m)[None, :]
    if inside_bin and obs.open_span_px is not None and obs.bin_region is not None:
        ang = bins_to_angles(np.arange(N_BINS))[:, None]
        keep = keep & open_fingers_inside(u, v, ang, obs.open_span_px, obs.bin_region)
    if min_score:
        keep = keep & (scores >= min_score)
    scores = np.where(keep, scores, -np.inf)
    flat = scores.ravel()
    limit = min(limit, int(keep.sum()))
    if limit <= 0:
        return []
    top = np.argpartition(-flat, limit - 1)[:limit]
    top = top[np.argsort(-flat[top], kind="stable")]
    k, p = np.divmod(top, scores.shape[1])
    ang = bins_to_angles(k)
    return [Grasp(float(u[j]), float(v[j]), float(a), float(flat[t])) for t, j, a in zip(top, p, ang)]
