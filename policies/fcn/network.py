"""The grasp networks: the paper's AlexNet-style FCN and a fast variant, both fully convolutional.

Both map an RGB image to 36 channels = 18 angle bins x (fail, success) logits, at an output
stride of 32 frame pixels. A training crop gives a 1x1 output; a whole frame gives a map.

- `paper`: AlexNet conv1-5 (torchvision layout, so torchvision AlexNet weights load by name), a 6x6
  conv 256->4096, 1x1 4096->1024, 1x1 1024->36. Input 227x227: the 160 px crop is resized to 227, so
  the frame is scaled by 227/160 for the dense pass (objects are seen at the training scale).
- `fast`: the same head shape on a small backbone, fed at half scale (the 160 px crop becomes
  80x80, the frame 640x360). Stride 16 at half scale is again 32 frame pixels. About 60x fewer
  multiply-adds per frame than `paper`.
- `tiny`: the fast design at width 8 and input 32 (crop scaled by 1/5): for tests and quick checks.

The network's `input_px` (side of the crop it is trained on) and `scale` (network pixels per frame
pixel) are all a caller needs to feed crops and frames consistently.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from controller.errors import ModelFileError
from policies.angles import N_BINS

OUTPUT_CHANNELS = 2 * N_BINS
ARCHITECTURES = ("paper", "fast", "tiny")
# The paper's code subtracts a mean of 164 and does not scale; we also divide by 64 so that
# from-scratch training with Adam at the paper's rate is well conditioned.
PIXEL_MEAN = 164.0
PIXEL_SCALE = {"paper": 1.0, "fast": 1.0 / 64.0, "tiny": 1.0 / 64.0}


class GraspFCN(nn.Module):
    """Shared behaviour: input normalisation and the (N, 18, 2, H, W) view of the logits."""

    architecture: str = ""
    input_px: int = 0      # side of a training crop, in network pixels
    stride_px: int = 0     # output stride, in network pixels
    offset_px: float = 0.0  # network pixel under output cell (0, 0)'s receptive-field centre

    def normalise(self, rgb_uint8: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) uint8 or float 0..255 -> network input."""
        return (rgb_uint8.float() - PIXEL_MEAN) * PIXEL_SCALE[self.architecture]

    def logits(self, rgb: torch.Tensor) -> torch.Tensor:
        """(N, 18, 2, H', W') logits from 0..255 images."""
        out = self(self.normalise(rgb))
        n, _, h, w = out.shape
        return out.view(n, N_BINS, 2, h, w)

    def success_map(self, rgb: torch.Tensor) -> torch.Tensor:
        """(N, 18, H', W') probability of success per angle bin and output cell."""
        return torch.softmax(self.logits(rgb), dim=2)[:, :, 1]


class PaperFCN(GraspFCN):
    architecture = "paper"
    input_px = 227
    stride_px = 32
    offset_px = 113.0  # (227 - 1) / 2: the centre of the first 227 window

    def __init__(self, dropout: float = 0.5):
        super().__init__()
        # Index-for-index torchvision's alexnet().features, so its state-dict keys match.
        self.features = nn.Sequential(
            nn.Conv2d(3, 64, kernel_size=11, stride=4, padding=2), nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            nn.Conv2d(64, 192, kernel_size=5, padding=2), nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
            nn.Conv2d(192, 384, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(384, 256, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2),
        )
        self.head = nn.Sequential(
            nn.Conv2d(256, 4096, kernel_size=6), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Conv2d(4096, 1024, kernel_size=1), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Conv2d(1024, OUTPUT_CHANNELS, kernel_size=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))

    def freeze_backbone(self) -> None:
        """The paper keeps the ImageNet conv1-5 fixed and trains the head only."""
        for p in self.features.parameters():
            p.requires_grad_(False)


class FastFCN(GraspFCN):
    """A small backbone at reduced input size; `input_px` must be a multiple of 16."""

    architecture = "fast"
    stride_px = 16

    def __init__(self, width: int = 32, input_px: int = 80, dropout: float = 0.2, architecture: str = "fast"):
        super().__init__()
        self.architecture = architecture
        self.input_px = input_px
        self.offset_px = (input_px - 1) / 2
        w, k = width, input_px // 16
        self.features = nn.Sequential(
            nn.Conv2d(3, w, kernel_size=5, stride=2, padding=2), nn.ReLU(inplace=True),       # /2
            nn.MaxPool2d(2),                                                                    # /4
            nn.Conv2d(w, 2 * w, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.MaxPool2d(2),                                                                    # /8
            nn.Conv2d(2 * w, 2 * w, kernel_size=3, padding=1), nn.ReLU(inplace=True),
            nn.MaxPool2d(2),                                                                    # /16
        )
        self.head = nn.Sequential(
            nn.Conv2d(2 * w, 4 * w, kernel_size=k), nn.ReLU(inplace=True), nn.Dropout(dropout),  # 1x1 on a crop
            nn.Conv2d(4 * w, 4 * w, kernel_size=1), nn.ReLU(inplace=True),
            nn.Conv2d(4 * w, OUTPUT_CHANNELS, kernel_size=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))

    def freeze_backbone(self) -> None:
        for p in self.features.parameters():
            p.requires_grad_(False)


def build(architecture: str) -> GraspFCN:
    if architecture == "paper":
        return PaperFCN()
    if architecture == "fast":
        return FastFCN(width=32, input_px=80)
    if architecture == "tiny":
        return FastFCN(width=8, input_px=32, architecture="tiny")
    raise ValueError(f"architecture: unknown '{architecture}'; known: {', '.join(ARCHITECTURES)}")


def scale_for(net: GraspFCN, crop_px: int) -> float:
    """Network pixels per frame pixel when `crop_px` frame pixels become one network input."""
    return net.input_px / crop_px


def load_alexnet_features(net: PaperFCN, path: str | Path) -> int:
    """Load conv1-5 from a torchvision-format AlexNet state dict (`.pth` or `.safetensors`).

    Only `features.*` keys are used (the classifier is not ours). Returns how many tensors were
    loaded; raises ModelFileError naming the first missing or mis-shaped key.
    """
    path = Path(path)
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state = load_file(str(path))
        else:
            state = torch.load(str(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such AlexNet weights file") from None
    except Exception as exc:  # torch/safetensors raise many types for a bad file
        raise ModelFileError(f"{path}: not a torchvision AlexNet state dict ({type(exc).__name__})") from None
    if not isinstance(state, dict):
        raise ModelFileError(f"{path}: not a state dict (got {type(state).__name__})")
    own = net.features.state_dict()
    loaded = {}
    for key, tensor in own.items():
        src = state.get(f"features.{key}")
        if src is None:
            raise ModelFileError(f"{path}: missing features.{key}; expected torchvision alexnet() weights")
        if tuple(src.shape) != tuple(tensor.shape):
            raise ModelFileError(f"{path}: features.{key} has shape {tuple(src.shape)}, expected {tuple(tensor.shape)}")
        loaded[key] = src.float()
    net.features.load_state_dict(loaded)
    return len(loaded)
