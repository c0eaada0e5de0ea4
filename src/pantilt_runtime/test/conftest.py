"""Fixtures the pantilt_runtime tests share."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def context() -> Iterator[Context]:
    """An initialised rclpy context of its own, shut down after the test."""
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
