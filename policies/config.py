"""The fields every `[policy]` section has; each policy's config model extends it."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from adapters.core.config import StrictModel


class PolicyConfig(StrictModel):
    type: str
    model: str = ""
    """Path of a trained model (safetensors with its JSON sidecar), for the learned policies; a relative
    path is looked up in the current directory, then in graspcell's own tree (the shipped models/)."""
    top_k: int = Field(default=1, ge=1, le=1000)
    """Explore: choose uniformly among the k best grasps instead of always the best."""
    seed: int | None = Field(default=None, ge=0)
    """Seed of the policy's own randomness; default: the cell's seed."""
    pick_height_m: float | None = Field(default=None, ge=0, le=0.5)
    """Send the fingertips to this height above the bin floor at every grasp, whatever the camera
    sees there, as the paper's code did (DeepClaw picks at a constant z per task: 4 cm in its
    robot frame for random collection, 2.5 cm for the heuristic). Default: below the top seen at the
    grasp point by the world's insertion depth."""


SHIPPED_ROOT = Path(__file__).resolve().parent.parent


def model_path(model: str) -> Path:
    """Where `[policy] model` points: as given when it exists there, else beside graspcell's own tree."""
    path = Path(model).expanduser()
    if path.is_absolute() or path.exists():
        return path
    shipped = SHIPPED_ROOT / path
    return shipped if shipped.exists() else path
