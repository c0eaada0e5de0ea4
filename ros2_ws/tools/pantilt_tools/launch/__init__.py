"""A small launch library: ``ros2 launch`` is not installable from the ROS PyPI wheels.

Each node runs as its own process (its own process group), resolved the way ``ros2 run`` resolves
it (``<prefix>/lib/<pkg>/<exe>`` from the ament index) and started with ``--ros-args`` (name,
namespace, parameter files, overrides, remappings). Every output line is prefixed with the node's
name; SIGINT/SIGTERM are forwarded and escalated (SIGINT, then SIGTERM, then SIGKILL); a required
node's death ends the launch; a respawning node is restarted; stale Fast DDS shared-memory files are
cleaned after a child was killed.

Example::

    from pantilt_tools.launch import Launch, Node

    with Launch([Node('stewart_disturbance', 'disturbance', required=True)], isolated_domain=True) as launch:
        code = launch.wait(timeout=10.0)
"""

from __future__ import annotations

from pantilt_tools.launch.cli import launch_main, parameter_override
from pantilt_tools.launch.environment import (
    clean_shared_memory,
    default_profile_path,
    domain_is_free,
    free_domain_id,
    launch_environment,
)
from pantilt_tools.launch.errors import LaunchError
from pantilt_tools.launch.launcher import Launch
from pantilt_tools.launch.node import Node
from pantilt_tools.launch.paths import config_path, workspace_dir
from pantilt_tools.launch.resolve import resolve_executable

__all__ = [
    'Launch',
    'LaunchError',
    'Node',
    'clean_shared_memory',
    'config_path',
    'default_profile_path',
    'domain_is_free',
    'free_domain_id',
    'launch_environment',
    'launch_main',
    'parameter_override',
    'resolve_executable',
    'workspace_dir',
]
