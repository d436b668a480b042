"""The fields every `[policy]` section has; each policy's config model extends it."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from adapters.core.config import AdapterConfig


class PolicyConfig(AdapterConfig):
    seed: int | None = Field(default=None, ge=0)
    """Seed of the policy's own randomness; default: the cell's seed."""

    def seed_or(self, cell_seed: int) -> int:
        """The policy's seed: its own when set, else the cell's."""
        return cell_seed if self.seed is None else self.seed


SHIPPED_ROOT = Path(__file__).resolve().parent.parent


def model_path(model: str) -> Path:
    """Where `[policy] model` points: as given when it exists there, else beside graspcell's own tree."""
    path = Path(model).expanduser()
    if path.is_absolute() or path.exists():
        return path
    shipped = SHIPPED_ROOT / path
    return shipped if shipped.exists() else path
