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
