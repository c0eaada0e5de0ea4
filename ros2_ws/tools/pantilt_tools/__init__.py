"""pantilt workspace tools: launch library, ros2 command, experiment runner and benchmarks."""
