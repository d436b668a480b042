"""Grasp policies: image in, ranked grasps out. Only `policies.fcn` (the learned `fcn` and `sampling_cnn`) imports torch."""
