"""Grasp policies: image in, ranked grasps out.

`dataset.py` is the grasp dataset format (graspcell.dataset/1) and its reader: the learned policies
train from it and the controller writes and checks it through it. Only `policies.fcn` (the learned
`fcn` and `sampling_cnn`) imports torch."""
