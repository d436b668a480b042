"""The learned grasp policies (`fcn`, `sampling_cnn`): the network, its checkpoint files, the dataset format
and the training data pipeline, training. Torch is imported here and nowhere else (dataset.py and config.py
do without it)."""
