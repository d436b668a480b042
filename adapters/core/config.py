"""Config on the ground floor: the base of every section, the base of the adapter sections, and the
small context an adapter or a policy gets beside its own section.

An adapter or policy is built from its own section (`[world]`, `[gripper]`, `[policy]`) and a
`CellContext`: it never sees the rest of the job's config, so what it may depend on is written here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class StrictModel(BaseModel):
    # allow_inf_nan: TOML reads `inf` and `nan` as floats; no key of ours means either
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, use_attribute_docstrings=True,
                              allow_inf_nan=False)


class AdapterConfig(StrictModel):
    """The base of the `[world]`, `[gripper]` and `[policy]` sections: the `type` chooses the adapter
    (and so the model that validates the rest of the section)."""

    type: str
    """Which registered adapter or policy this section builds; an unknown name lists the known ones."""


class CameraConfig(StrictModel):
    width: int = Field(default=1280, ge=32, le=4096)
    """Render / capture width in pixels; intrinsics are the D435's scaled to it."""
    height: int = Field(default=720, ge=32, le=4096)
    """Render / capture height in pixels."""
    height_m: float = Field(default=1.0, gt=0.3, le=3.0)
    """Camera height above the table."""
    model: Literal["d435", "ideal"] = "d435"
    """What the simulated cell's camera sees (a real cell's frames are the device's own, whatever
    this says): `d435` — a RealSense D435, with its depth noise at each pixel's distance, no depth in
    the band beside step edges the right imager cannot see nor on the cans' metal lids, a light from
    a direction with shadows, per-scene exposure and white balance, sensor noise and printed labels,
    seeded from the scene seed (adapters/pybullet/camera_model.py, docs/calibration.md "The
    camera"); `ideal` — the renderer's perfect frame (flat colours, exact depth)."""
    render: Literal["roi", "full"] = "roi"
    """How the simulated cell renders its overhead frame: `roi` — only the region of interest (the
    pick bin's floor, `Observation.bin_region`, and `roi_margin_px` around it, walls included)
    through an off-centre frustum, placed into the empty cell's view (the table and bins rendered
    once without objects; with `d435`, once per scene under its light): inside that region the frame
    is the full render's (tests/test_render_roi.py), outside it an object overhanging the bin's
    walls does not show; `full` — the whole frame, every capture (adapters/pybullet/world.py)."""
    roi_margin_px: int = Field(default=88, ge=0, le=4096)
    """`render = "roi"`: pixels (at 1280 px frame width, scaled with it) rendered around the bin's
    floor; at least half of [collect] crop_px, so every dataset crop lies in the rendered region."""


@dataclass(frozen=True)
class CellContext:
    """What an adapter or a policy may know of the cell beyond its own section."""

    seed: int                  # the cell's base seed ([cell] seed)
    camera: CameraConfig       # [camera]
    objects: str               # the object set a world fills its bin from ([task] objects)
    num_objects: int           # objects per scene ([task] num_objects)
