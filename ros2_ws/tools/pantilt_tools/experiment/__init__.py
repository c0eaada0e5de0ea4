"""Experiments: scenarios, the in-process closed loop, the graph runner, the paper's tables."""
