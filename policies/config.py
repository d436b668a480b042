"""The fields every `[policy]` section has; each policy's config model extends it."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import ClassVar

from pydantic import Field

from adapters.core.config import AdapterConfig


class PolicyConfig(AdapterConfig):
    needs_scene_truth: ClassVar[bool] = False
    """The policy reads the simulator's ground truth (an upper bound, no policy for a real cell): on
    the config model so that a swap can be refused without importing the policy (torch)."""

    push: bool = False
    """Push with the closed fingers where no grasp reaches the policy's bar (policies/push.py chooses
    where; `truth` pushes with the simulator's exact poses). Off unless set: the paper's protocol had
    no push; config/default.toml turns it on."""

    # The push rule's own settings (policies/push.py): read only when `push` is on.
    push_length_m: float = Field(default=0.10, gt=0, le=0.3)
    """How far the closed fingertips travel: Zeng et al. 2018 (VPG, IROS) push 10 cm, enough to take a
    ball out of a corner and short enough that it seldom reaches the far side of the bin."""
    push_height_m: float = Field(default=0.015, gt=0, le=0.1)
    """Fingertips' height above the bin floor during the push: below the centre of the lowest object
    in the shipped catalogues (the banana lying down, 36 mm thick: 18 mm; the racquetball's is at
    27.7 mm), so every object meets the fingers below its widest part and is driven, not ridden over;
    above the floor by four times a D435's depth noise at 1 m (3.6 mm at 848 x 480), so the tips do
    not drag on it."""
    push_min_height_m: float = Field(default=0.01, gt=0, le=0.1)
    """What stands more than this above the floor is an object: three times the D435's depth noise at
    1 m (Intel's formula, 2.4-3.6 mm), so floor noise never segments as one."""
    push_min_area_m2: float = Field(default=1e-3, ge=0, le=0.01)
    """Smaller standing blobs are noise, not objects: the simulated D435's correlated depth noise
    left blobs of up to 7e-4 m2 standing 1-2 cm above a bare floor even after the 5 x 5 median
    (measured in the pybullet cell at 640 x 360); 1e-3 m2 is still under half the smallest object's
    footprint in the catalogues (the racquetball, 55 mm across: 2.4e-3 m2)."""
    push_clearance_m: float = Field(default=0.005, ge=0, le=0.05)
    """The floor must be clear this far around the closed fingertips' footprint where they go down:
    the bin region's own inset from the walls (FLOOR_EDGE_M, 5 mm) and about a pixel's depth noise."""
    push_finger_thickness_m: float = Field(default=0.02, gt=0, le=0.1)
    """A finger's thickness along the closing direction (`truth`'s `finger_thickness_m`): the closed
    fingers' footprint and the open fingers' landing zones."""
    push_margin_m: float = Field(default=0.01, ge=0, le=0.1)
    """An object fits between the open fingers with this to spare (`truth`'s `margin_m`)."""
    push_too_wide: bool = False
    """Also push what is wider than the stroke whichever way it lies (the flat cracker box), to turn it
    against a wall. Off: sliding does not make such a box fit, and a push cannot tip it onto a narrow
    side (a 72 mm-high, 158 mm-wide box pushed at its top needs a force over 1.1 x its weight to pivot
    about its far edge, while the floor's friction, 0.5 x its weight, lets it slide first); in
    benchmarks/push_rule.py no such push left a sugar or cracker box graspable (0 of 8); in the
    pybullet cell 9 pushes of a flat cracker box moved it in 1 (docs/results.md)."""
    push_insertion_m: float = Field(default=0.05, ge=0, le=0.15)
    """How far below an object's top the fingertips go in a grasp (`truth`'s `insertion_m`, the world's
    default): something higher in a finger's landing zone blocks that grasp."""

    seed: int | None = Field(default=None, ge=0)
    """Seed of the policy's own randomness; default: the cell's seed."""

    def seed_or(self, cell_seed: int) -> int:
        """The policy's seed: its own when set, else the cell's."""
        return cell_seed if self.seed is None else self.seed


SHIPPED_MODELS = Path(str(resources.files("policies.shipped_models")))
"""The shipped models: models/ in the tree, package data in an installed wheel (setup.py)."""


def model_path(model: str) -> Path:
    """Where `[policy] model` points: as given when it exists there, else `models/NAME` among the
    shipped models (so the default config runs from any directory). `M` also finds `M.safetensors`,
    the file `graspcell train --out M` writes."""
    path = Path(model).expanduser()
    spellings = [path] if path.suffix == ".safetensors" or not path.name else [path, path.with_name(path.name + ".safetensors")]
    for spelling in spellings:
        if spelling.exists():
            return spelling
    if path.parts[:1] == ("models",):
        for spelling in spellings:
            shipped = SHIPPED_MODELS.joinpath(*spelling.parts[1:])
            if shipped.exists():
                return shipped
    return path
