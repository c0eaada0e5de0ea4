"""The environment launched nodes get: DDS domain, discovery range, Fast DDS profile; SHM clean-up."""

from __future__ import annotations

import os
import random
import shutil
import socket
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

from pantilt_tools.launch.errors import LaunchError
from pantilt_tools.launch.paths import workspace_dir

DISCOVERY_RANGES = ('SUBNET', 'LOCALHOST', 'OFF', 'SYSTEM_DEFAULT')
# Fast DDS / RTPS well-known ports (RTPS 2.x spec 9.6.1.1): PB + DG·domain + d1 + PG·participant.
_PORT_BASE = 7400
_DOMAIN_GAIN = 250
_PARTICIPANT_GAIN = 2
_UNICAST_OFFSET = 10
_PARTICIPANTS_PROBED = 8
# Domain ids whose ports stay below the Linux ephemeral range (32768) are 0..101 (ROS 2 docs).
ISOLATED_DOMAIN_RANGE = (1, 101)


def default_profile_path() -> Path:
    """Return the project's Fast DDS XML profile (``ros2_ws/config/fastdds_profile.xml``).

    ``PANTILT_WS`` (exported by ``ros2_ws/setup.bash``) wins over the path relative to this file.
    """
    return workspace_dir() / 'config' / 'fastdds_profile.xml'


def _domain_ports(domain_id: int) -> list[int]:
    """Return the unicast discovery/user ports of the first participants of a domain."""
    first = _PORT_BASE + _DOMAIN_GAIN * domain_id + _UNICAST_OFFSET
    ports = []
    for participant in range(_PARTICIPANTS_PROBED):
        p = first + _PARTICIPANT_GAIN * participant
        ports += [p, p + 1]
    return ports


def domain_is_free(domain_id: int, shm_dir: Path = Path('/dev/shm')) -> bool:
    """Tell whether no DDS participant of ``domain_id`` seems alive on this host.

    A participant holds its unicast UDP ports (and shared-memory port files named after them);
    the first few participant slots are probed.

    Args:
        domain_id: ROS domain id (0..232).
        shm_dir: Where Fast DDS keeps its shared-memory files.

    Returns:
        True if every probed port could be bound and no port file exists.
    """
    for port in _domain_ports(domain_id):
        if (shm_dir / f'fastrtps_port{port}').exists():
            return False
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(('0.0.0.0', port))
            except OSError:
                return False
    return True


def free_domain_id(rng: random.Random | None = None, exclude: frozenset[int] = frozenset()) -> int:
    """Pick a random ROS domain id in ``ISOLATED_DOMAIN_RANGE`` that no participant uses now.

    Args:
        rng: Random generator (default: a system-seeded one).
        exclude: Ids never to return.

    Returns:
        The domain id.

    Raises:
        LaunchError: If every id in the range is in use.
    """
    rng = rng or random.SystemRandom()
    low, high = ISOLATED_DOMAIN_RANGE
    candidates = [d for d in range(low, high + 1) if d not in exclude]
    rng.shuffle(candidates)
    for d in candidates:
        if domain_is_free(d):
            return d
    raise LaunchError(f'no free ROS domain id in {low}..{high}')


def launch_environment(
    base: Mapping[str, str] | None = None,
    *,
    domain_id: int | None = None,
    discovery_range: str | None = 'LOCALHOST',
) -> dict[str, str]:
    """Build the environment of launched nodes.

    Args:
        base: Starting environment (default ``os.environ``).
        domain_id: ``ROS_DOMAIN_ID`` to set (None keeps the inherited one).
        discovery_range: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` to set (None keeps the inherited one).

    Returns:
        The environment: also ``FASTRTPS_DEFAULT_PROFILES_FILE`` set to the project profile unless
        already set, ``PYTHONUNBUFFERED=1`` so that output lines arrive as they are written, and
        ``OPENBLAS_NUM_THREADS=1`` unless set: numpy's OpenBLAS otherwise starts a worker per core that
        spins after each call; on the 2-core machines the controller's worker took 12 % of a core for
        its small least-squares fits and competed with the drive loop (docs/hardware.md, fifth series).

    Raises:
        LaunchError: On a domain id outside 0..232 or an unknown discovery range.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        if not 0 <= domain_id <= 232:
            raise LaunchError(f'domain_id: {domain_id} must be in 0..232')
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if discovery_range is not None:
        if discovery_range not in DISCOVERY_RANGES:
            choices = ', '.join(DISCOVERY_RANGES)
            raise LaunchError(f'discovery_range: {discovery_range!r} must be one of {choices}')
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery_range
    if not env.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(default_profile_path())
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('OPENBLAS_NUM_THREADS', '1')
    return env


def fastdds_command() -> str | None:
    """Return the ``fastdds`` CLI: the one next to this interpreter (the venv's), else on PATH."""
    local = Path(sys.executable).parent / 'fastdds'
    if local.is_file() and os.access(local, os.X_OK):
        return str(local)
    return shutil.which('fastdds')


def clean_shared_memory(timeout_s: float = 20.0) -> bool:
    """Remove stale Fast DDS shared-memory files (``fastdds shm clean``; files in use are kept).

    Args:
        timeout_s: Limit on the clean-up run, s.

    Returns:
        True if the clean-up ran and succeeded.
    """
    cmd = fastdds_command()
    if cmd is None:
        return False
    try:
        result = subprocess.run([cmd, 'shm', 'clean'], capture_output=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return result.returncode == 0
