"""The ground floor: the vocabulary that adapters, policies and the controller all stand on.

Nothing here imports the controller, an adapter, a policy, the bus, torch or pybullet:

- `errors`: the one exception tree, with exit codes;
- `values`: what one pick cycle exchanges (Observation, ToolTarget, Motion, Grip, Outcome);
- `profiles`: the physical facts of the finger configurations (the names rg6, omni2, omni4 come from here);
- `camera`: the pinhole camera model and its config section;
- `config`: StrictModel, the base of every config section.
"""
