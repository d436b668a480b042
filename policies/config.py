"""The fields every `[policy]` section has; each policy's config model extends it."""

from __future__ import annotations

from pydantic import Field

from adapters.config import StrictModel


class PolicyConfig(StrictModel):
    type: str
    model: str = ""
    """Path of a trained model (safetensors with its JSON sidecar), for the learned policies."""
    top_k: int = Field(default=1, ge=1, le=1000)
    """Explore: choose uniformly among the k best grasps instead of always the best."""
    seed: int | None = Field(default=None, ge=0)
    """Seed of the policy's own randomness; default: the cell's seed."""
