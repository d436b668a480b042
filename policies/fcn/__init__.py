"""The learned grasp policies' network, model files, data pipeline and training (imports torch)."""
