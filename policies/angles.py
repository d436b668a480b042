"""The one angle-bin convention of graspcell: 18 bins over [0, pi).

A parallel-jaw grasp closing along theta is the same grasp as one closing along theta + pi, so
angles are folded to [0, pi) first. Bin k covers [k*w, (k+1)*w) with w = pi/18 (10 degrees) and
its angle is the bin centre (k + 0.5)*w. Angles are in image pixels, measured from +u towards +v
(v down), as everywhere in graspcell.

The paper's own files disagree on the bin centre (k+0.5 in one, k-0.5 in another); this module is
the single place the convention lives, and `CONVENTION` is written into every model's sidecar so a
model trained under another convention is refused rather than silently misread.

Rotating an image by m*w (in the same +u-towards-+v sense) maps a grasp in bin k to bin k+m mod 18:
`shift_bin` is what the training augmentation uses.
"""

from __future__ import annotations

import math

import numpy as np

N_BINS = 18
BIN_WIDTH = math.pi / N_BINS
CONVENTION = "graspcell.angles/1: 18 bins over [0,pi), bin k=[k*pi/18,(k+1)*pi/18), centre (k+0.5)*pi/18, from +u towards +v"


def fold(angle: float) -> float:
    """`angle` folded into [0, pi) (parallel-jaw symmetry)."""
    a = math.fmod(angle, math.pi)
    if a < 0:
        a += math.pi
    # fmod of a value just below a multiple of pi can round up to pi itself
    return 0.0 if a >= math.pi else a


def angle_to_bin(angle: float) -> int:
    """The bin holding `angle` (any real value; folded first)."""
    return int(fold(angle) // BIN_WIDTH) % N_BINS


def bin_to_angle(k: int) -> float:
    """The centre angle of bin `k`, in [0, pi); `k` outside 0..17 wraps."""
    return ((int(k) % N_BINS) + 0.5) * BIN_WIDTH


def angles_to_bins(angles: np.ndarray) -> np.ndarray:
    """Vectorised `angle_to_bin` (int64 array of the same shape)."""
    folded = np.mod(np.asarray(angles, dtype=np.float64), math.pi)
    return (np.floor(folded / BIN_WIDTH).astype(np.int64)) % N_BINS


def bins_to_angles(bins: np.ndarray) -> np.ndarray:
    """Vectorised `bin_to_angle`."""
    return (np.mod(np.asarray(bins, dtype=np.int64), N_BINS) + 0.5) * BIN_WIDTH


def shift_bin(k: int | np.ndarray, steps: int | np.ndarray) -> int | np.ndarray:
    """The bin of a grasp in bin `k` after the image is rotated by `steps` * 10 degrees."""
    return (k + steps) % N_BINS
