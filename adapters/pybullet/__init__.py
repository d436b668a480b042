"""The simulated cell on pybullet: the world (composing the scene and the tool), grippers, object sets.
The only package that imports pybullet (its `config` module does not, so loading a config never needs
the simulator)."""
