"""The `sampling_cnn` policy: the patch-based comparison to the FCN, with the same network.

    [policy]
    type = "sampling_cnn"
    model = "models/rigidsoft.safetensors"
    samples = 0        # 0: as many centres as the fcn's dense pass scores over the same region

N centres are drawn uniformly in the bin (seeded), a training-size crop is cut around each and
resized to the network's input, and each crop is scored for all 18 angles. It exists to measure the
FCN's speed-up at equal density of predictions (the paper's table), so it is made as fast as a
patch method fairly can be: crops are batched, and since a crop's head output is 1x1 the head's
convolutions are evaluated as the equivalent linear layers (about 10x faster on CPU than a conv
whose kernel covers its whole input), a depthwise one as one dot product per channel (0.30 ms
against the grouped conv's 0.43 ms for 64 crops of `fast`).
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from adapters.core.config import CellContext
from adapters.core.values import Observation
from policies.angles import N_BINS
from policies.base import Grasp, above_floor
from policies.fcn.config import SamplingPolicyConfig
from policies.fcn.policy import FcnPolicy, fitting, padded_region, ranked


def head_as_linear(head: torch.nn.Sequential) -> list[tuple | None]:
    """The head's convs as (weight, bias) of linear layers on the flattened feature map, or
    (weight, bias, "depthwise") for a depthwise conv whose kernel covers the map (one dot product
    per channel); None for the activations and dropouts between them (applied as ReLU / identity
    at inference)."""
    out = []
    for layer in head:
        if isinstance(layer, torch.nn.Conv2d):
            weight, bias = layer.weight.detach().reshape(layer.out_channels, -1), layer.bias.detach()
            if layer.groups == 1:
                out.append((weight, bias))
            elif layer.groups == layer.in_channels == layer.out_channels:
                out.append((weight, bias, "depthwise"))
            else:
                raise ValueError(f"head_as_linear: a conv with {layer.groups} groups is neither dense nor depthwise")
        elif isinstance(layer, torch.nn.ReLU):
            out.append(None)
    return out


class SamplingPolicy(FcnPolicy):
    name = "sampling_cnn"

    def __init__(self, cfg: SamplingPolicyConfig, context: CellContext):
        super().__init__(cfg, context)
        self._rng = np.random.default_rng(cfg.seed_or(context.seed))

    def load(self) -> None:
        super().load()
        self._linear = head_as_linear(self.net.head)

    def density_samples(self, obs: Observation) -> int:
        """How many output cells the fcn's dense pass has over the same region."""
        img, _, _ = padded_region(obs, self.cfg.region == "bin", self.crop_px // 2)
        h, w = (round(s * self.scale) for s in img.shape[:2])
        rows = (h - self.net.input_px) // self.net.stride_px + 1
        cols = (w - self.net.input_px) // self.net.stride_px + 1
        return max(1, rows * cols)

    def crops(self, obs: Observation, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
        """(N, 3, S, S) uint8 crops of `crop_px` around each centre, resized to the input size S."""
        half = self.crop_px // 2
        img, u0, v0 = padded_region(obs, False, half)  # mirrored frame: every centre has a full crop
        side = self.net.input_px
        out = np.empty((len(us), side, side, 3), dtype=np.uint8)
        for i, (u, v) in enumerate(zip(us, vs)):
            cu, cv_ = int(round(u)) - u0, int(round(v)) - v0
            patch = img[cv_ - half: cv_ - half + self.crop_px, cu - half: cu - half + self.crop_px]
            out[i] = patch if side == self.crop_px else cv2.resize(
                patch, (side, side), interpolation=cv2.INTER_AREA if side < self.crop_px else cv2.INTER_LINEAR)
        return out.transpose(0, 3, 1, 2)

    def score(self, crops: np.ndarray) -> np.ndarray:
        """(N, 18) success probabilities of N crops."""
        net = self.net
        result = []
        with torch.inference_mode():
            for start in range(0, len(crops), self.cfg.batch):
                x = net.normalise(torch.from_numpy(np.ascontiguousarray(crops[start:start + self.cfg.batch])))
                z = net.features(x).flatten(1)
                for step in self._linear:
                    if step is None:
                        z = F.relu(z)
                    elif len(step) == 3:   # depthwise: channel c's map . channel c's kernel
                        z = torch.einsum("ncp,cp->nc", z.view(len(z), step[0].shape[0], -1), step[0]) + step[1]
                    else:
                        z = F.linear(z, *step)
                result.append(torch.softmax(z.view(-1, N_BINS, 2), dim=2)[:, :, 1])
        return torch.cat(result).numpy()

    def rank(self, observation: Observation) -> list[Grasp]:
        if self.net is None:
            self.load()
        self._fit(observation)
        n = self.cfg.samples or self.density_samples(observation)
        u0, v0, u1, v1 = observation.search_region
        us = self._rng.uniform(u0, u1 - 1, size=n)
        vs = self._rng.uniform(v0, v1 - 1, size=n)
        if self.cfg.min_height_m:
            # centres on bare floor are dropped before their crops are scored, not after (ranked would
            # drop them anyway; each costs a forward pass)
            standing = above_floor(observation, us, vs, self.cfg.min_height_m)
            us, vs = us[standing], vs[standing]
        probs = self.score(self.crops(observation, us, vs)) if len(us) else np.empty((0, N_BINS))   # (N, 18)
        return fitting(ranked(probs.T, us, vs, observation, self.cfg.max_grasps, self.cfg.inside_bin,
                              min_score=self.cfg.min_score), observation, self.cfg)
