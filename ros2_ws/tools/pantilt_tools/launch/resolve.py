"""Executable resolution the way ``ros2 run`` does it."""

from __future__ import annotations

import os
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from pantilt_tools.launch.errors import LaunchError


def resolve_executable(package: str, executable: str) -> Path:
    """Find ``<prefix>/lib/<package>/<executable>`` through the ament index, as ``ros2 run`` does.

    Args:
        package: ROS package name (looked up in ``AMENT_PREFIX_PATH`` at call time).
        executable: Executable (console script) name inside the package.

    Returns:
        The absolute path of the executable file.

    Raises:
        LaunchError: With ros2run's message: ``Package '<pkg>' not found`` or
            ``No executable found`` (the latter naming the package, executable and what exists).
    """
    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError):
        raise LaunchError(f"Package '{package}' not found") from None
    lib_dir = Path(prefix) / 'lib' / package
    path = lib_dir / executable
    if path.is_file() and os.access(path, os.X_OK):
        return path
    available = sorted(p.name for p in lib_dir.iterdir() if p.is_file() and os.access(p, os.X_OK)) \
        if lib_dir.is_dir() else []
    hint = f" (package '{package}' has: {', '.join(available)})" if available \
        else f" (package '{package}' has no executables in {lib_dir})"
    raise LaunchError(f"No executable found: '{executable}'{hint}")
