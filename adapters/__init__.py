"""Worlds and grippers: the cell's hardware, real or simulated, behind small interfaces.

Nothing here imports the controller, the bus or torch; the simulator is imported only by
`adapters.pybullet` and the hardware drivers only by `adapters.real`.
"""
