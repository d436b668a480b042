"""The `[policy]` sections of the learned policies; torch-free, so validating a config is cheap."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import Field

from policies.config import PolicyConfig

#: the network architectures (policies/fcn/network.py builds them); here so torch-free code can check names
ARCHITECTURES = ("paper", "fast", "tiny")


class LearnedPolicyConfig(PolicyConfig):
    """What both learned policies share: the model file, torch's threads, how many grasps they rank,
    and where."""

    model: str = ""
    """Path of a trained model (safetensors with its JSON sidecar); a relative path is looked up in
    the current directory, then in graspcell's own tree (the shipped models/)."""
    threads: int | None = Field(default=None, ge=1, le=256)
    """torch threads for inference; default: the machine's cores."""
    max_grasps: int = Field(default=5000, ge=1, le=100_000)
    """How many of the best-scored grasps to hand the runner (failure memory skips among them): with a
    wide memory, 200 could all lie in remembered places and end a trial `no_grasp` with objects left
    (measured: 6 of 10 trials); 5,000 costs about 18 ms of t_c."""
    region: Literal["bin", "frame"] = "bin"
    """`fcn`: dense pass over the bin region (widened by half a crop) or over the whole frame;
    `sampling_cnn`: where centres are drawn."""
    inside_bin: bool = True
    """Drop grasps whose open fingers would land outside the bin region (on its walls), when the
    world reports the fingers' span (`Observation.open_span_px`)."""
    min_height_m: float | None = Field(default=0.01, ge=0, le=0.5)
    """Drop grasps centred where the depth image shows bare bin floor (less than this above it, the
    floor being the farthest thing in the bin): a grasp there closes on nothing. Measured: 48 of the 59
    empty grasps of a model trained on guided data alone were centred on the floor (docs/results.md).
    None or 0: off (no depth image: off too)."""
    fit_check: bool = False
    """Drop grasps where what stands under the centre does not fit between the open fingers, judged on
    the depth along the closing line (policies.depth_lines.fits_between_fingers): the flat cracker box, 158 mm
    under 150 mm fingers, took 48 of the D435 model's 288 grasps on fresh scenes (8 succeeded: the box
    on its side). Off unless set: config/default.toml turns it on (chosen on the selection scenes,
    docs/results.md); the paper's protocol (`graspcell reproduce`) offered every grasp."""
    fit_margin_m: float = Field(default=0.01, ge=0, le=0.1)
    """With `fit_check`: what fits has this to spare on each side (`truth`'s `margin_m`)."""
    fit_insertion_m: float = Field(default=0.05, ge=0, le=0.15)
    """With `fit_check`: how far under the top seen at the centre the fingertips go (the world's
    `insertion_m`; `truth`'s `insertion_m`)."""
    centre_grasps: bool = False
    """Move each grasp to the middle of the object under it, along the jaws and across them, judged on
    the depth (policies.depth_lines.centred_on_object): the network's grasps on a long object lie off
    its centre, where it swings out of the soft fingers (the D435 model dropped 66 of 117 grasps on the
    four long boxes and bottles on fresh scenes, `truth` 6 of 46). Off unless set."""
    min_score: float | None = Field(default=None, ge=0, le=1)
    """Offer only grasps the model gives at least this success probability: below it the cell ends
    the trial `no_grasp` instead of spending attempts it expects to fail (an object no top-down grasp
    can hold, such as a cracker box lying flat: wider than the soft fingers open). None: off (the
    paper's protocol attempts its best grasp whatever its score). 0: off too."""


class FcnPolicyConfig(LearnedPolicyConfig):
    type: Literal["fcn"] = "fcn"


class SamplingPolicyConfig(LearnedPolicyConfig):
    type: Literal["sampling_cnn"] = "sampling_cnn"
    samples: int = Field(default=0, ge=0, le=100_000)
    """Candidate centres per frame; 0: the fcn's number of output cells over the same region."""
    batch: int = Field(default=64, ge=1, le=4096)
    """Crops per forward pass (bounds memory)."""


@dataclass
class TrainSettings:
    architecture: str = "fast"
    epochs: int = 20
    batch_size: int = 128
    lr: float | None = None
    """A constant learning rate; None: the paper's schedule."""
    weight_decay: float = 0.0
    seed: int = 0
    patience: int = 4
    """Stop after this many epochs without a lower validation loss."""
    augment: bool = True
    freeze_backbone: bool = False
    alexnet_weights: str = ""
    """A torchvision AlexNet state dict for the `paper` backbone (then frozen, as in the paper)."""
    class_weight: str = "none"
    """`balanced`: weight each class's loss by 1 / (2 x its share of the training split), so rare
    successes count as much as the failures; `none`: the paper's plain cross-entropy."""
    max_steps: int | None = None
    """Stop after this many optimiser steps (benchmarks)."""
    threads: int | None = None
    device: str = "cpu"
    """`cpu`, `cuda` (this process's GPU: cuda:LOCAL_RANK under DDP) or `auto` (resolve_device)."""
