"""Where the workspace keeps its launch configuration (``ros2_ws/config``)."""

from __future__ import annotations

import os
from pathlib import Path


def workspace_dir() -> Path:
    """Return ``ros2_ws/``: ``PANTILT_WS`` (set by ``ros2_ws/setup.bash``), else relative to this file."""
    ws = os.environ.get('PANTILT_WS')
    return Path(ws) if ws else Path(__file__).resolve().parents[3]


def config_path(name: str) -> Path:
    """Return ``ros2_ws/config/<name>.yaml`` (whether or not it exists).

    Args:
        name: File stem, e.g. a node name (``disturbance``) or a preset (``presets/paper_0.3``).
    """
    return workspace_dir() / 'config' / f'{name}.yaml'
