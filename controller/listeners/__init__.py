"""Everything that watches the cycle: results, logs, the bus, the dataset. None of them changes state."""

from controller.listeners.base import CycleListener

__all__ = ["CycleListener"]
