"""Grasp policies: image in, ranked grasps out. Only `policies.fcn` and `policies.sampling` import torch."""
