"""The launch library's error type."""

from __future__ import annotations


class LaunchError(RuntimeError):
    """A launch could not be set up or started (missing package or executable, bad node set)."""
