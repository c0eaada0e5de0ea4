"""Fixtures shared by the pantilt_hw node tests."""

import pytest
import rclpy
from pantilt_runtime.executor import LowLatencyExecutor


@pytest.fixture
def ros():
    """A fresh rclpy context and an executor; ``add(node)`` spins a node there and destroys it after."""
    rclpy.init()
    executor = LowLatencyExecutor()
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    yield executor, add
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown()
