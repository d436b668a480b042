"""graspcell's controller: the pick cycle, the jobs around it, and its outside (CLI, bus, files)."""

__version__ = "0.1.0"
