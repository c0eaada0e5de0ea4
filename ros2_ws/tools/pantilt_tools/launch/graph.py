"""The project's nodes as launch ``Node`` descriptions (shared by the launch scripts and tools).

Every node takes its parameters from ``ros2_ws/config/<node name>.yaml`` when that file exists, then
from the extra files given, then from its ``ros_arguments`` (``-p`` overrides win over files).
"""

from __future__ import annotations

import atexit
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pantilt_tools.launch.errors import LaunchError
from pantilt_tools.launch.node import Node
from pantilt_tools.launch.paths import config_path

CONTROLLERS = ('asc', 'avc', 'off')


def node_parameters(name: str, extra: Sequence[str | Path] = (), *, quiet: bool = False) -> list[Path]:
    """Return the parameter files of node ``name``: its ``ros2_ws/config/<name>.yaml``, then ``extra``.

    Args:
        name: Node name.
        extra: More files, in order (later ones win).
        quiet: Do not report a missing ``<name>.yaml`` on stdout.

    Raises:
        LaunchError: If an extra file does not exist.
    """
    files = []
    own = config_path(name)
    if own.is_file():
        files.append(own)
    elif not quiet:
        print(f'[launch] {name}: no params file {own}, node defaults', file=sys.stdout, flush=True)
    for f in extra:
        path = Path(f)
        if not path.is_file():
            raise LaunchError(f'{name}: params file not found: {path}')
        files.append(path)
    return files


def resolve_preset(preset: str, node: str | None = None) -> Path:
    """Find a parameter preset file.

    Looked up as an existing path, else ``ros2_ws/config/<node>/<preset>.yaml``, else
    ``ros2_ws/config/<preset>.yaml``.

    Args:
        preset: A path or a preset name (e.g. ``yaw-0.3`` for node ``disturbance``).
        node: Node whose preset folder to search first.

    Raises:
        LaunchError: If none exists (the message lists the presets of ``node``).
    """
    path = Path(preset)
    if path.is_file():
        return path
    candidates = ([config_path(f'{node}/{preset}')] if node else []) + [config_path(preset)]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    folder = candidates[0].parent
    known = sorted(p.stem for p in folder.glob('*.yaml'))
    raise LaunchError(f"preset '{preset}': no such file, nor {' nor '.join(map(str, candidates))}"
                      + (f" (presets in {folder}: {', '.join(known)})" if known else ''))


def _sim_time(sim_time: bool) -> list[str]:
    return ['-p', 'use_sim_time:=true'] if sim_time else []


def _priority(thread_priority: int) -> list[str]:
    """``thread_priority`` (SCHED_FIFO, ``pantilt_runtime.realtime``) when not 0."""
    if not 0 <= thread_priority <= 99:
        raise LaunchError(f'thread priority must be in 0..99, got {thread_priority}')
    return ['-p', f'thread_priority:={thread_priority}'] if thread_priority else []


#: How far below the graph's SCHED_FIFO priority the disturbance node runs (docs/latency.md § 16).
RIG_PRIORITY_BELOW = 10


def rig_priority(thread_priority: int) -> int:
    """The disturbance node's priority in a graph whose other nodes run at ``thread_priority``.

    The Stewart platform is the test rig, not part of the pan/tilt system: its 100 Hz ticks (1–1.6 ms of
    work each here) must not hold up the image → command path when they coincide with a frame. 0 stays 0
    (the default scheduler); the result is at least 1.
    """
    _priority(thread_priority)   # the range check
    return max(1, thread_priority - RIG_PRIORITY_BELOW) if thread_priority else 0


def disturbance_node(*, extra_params: Sequence[str | Path] = (), sim_time: bool = False,
                     required: bool = True, quiet: bool = False, thread_priority: int = 0) -> Node:
    """The Stewart base-disturbance generator (``stewart_disturbance disturbance``)."""
    return Node('stewart_disturbance', 'disturbance', name='disturbance',
                parameters=node_parameters('disturbance', extra_params, quiet=quiet),
                ros_arguments=_sim_time(sim_time) + _priority(thread_priority), required=required)


def hardware_node(*, extra_params: Sequence[str | Path] = (), sim_time: bool = False, lockstep: bool = False,
                  quiet: bool = False, thread_priority: int = 0, backend: str = 'sim') -> Node:
    """The pan/tilt hardware node; with the ``sim`` backend and ``sim_time`` it owns time (/clock).

    ``backend``: ``sim`` (the simulator) or ``dynamixel`` (servos on a serial bus: the ``dynamixel.*``
    parameters name it; wall clock only). ``thread_priority``: SCHED_FIFO priority of its process (0: the
    default scheduler), as for the tracker and the controller.

    Raises:
        LaunchError: sim time or lock-step asked of a backend that is not the simulator.
    """
    args = ['-p', f'backend:={backend}', *_priority(thread_priority)]
    if backend != 'sim' and (sim_time or lockstep):
        raise LaunchError(f'hardware: sim time and lock-step are simulator modes, not for backend {backend}')
    if sim_time or lockstep:
        args += ['-p', 'sim_time:=true']
    if lockstep:
        args += ['-p', 'lockstep:=true']
    return Node('pantilt_hw', 'hardware', name='hardware',
                parameters=node_parameters('hardware', extra_params, quiet=quiet),
                ros_arguments=args, required=True)


def rig_emulator_node(*, link: str | Path, extra_params: Sequence[str | Path] = (), baud: int = 1_000_000,
                      ids: tuple[int, int] = (1, 2), quiet: bool = False, thread_priority: int = 0) -> Node:
    """The emulated Dynamixel rig (``pantilt_hw rig_emulator``): its bus behind the symlink ``link``.

    Its rig and camera come from ``ros2_ws/config/rigs/dynamixel-xm430.yaml`` and then ``extra_params``.
    ``thread_priority``: SCHED_FIFO priority of its process (0: the default scheduler). It stands for
    hardware that shares no CPU with the nodes, so its bus must answer on time: ``EMULATOR_PRIORITY``,
    above any node's, with the nodes on the default scheduler, so that the real-time threads of the
    machine stay within the kernel's real-time budget (``sched_rt_runtime_us``, 95 % of each second: the
    whole graph under SCHED_FIFO exceeds it on two cores and is stopped for up to 50 ms a second).
    """
    rig = config_path('rigs/dynamixel-xm430')
    files = [rig] if rig.is_file() else []
    return Node('pantilt_hw', 'rig_emulator', name='rig_emulator',
                arguments=['--link', str(link), '--baud', str(baud), '--ids', *(str(i) for i in ids)],
                parameters=[*files, *node_parameters('rig_emulator', extra_params, quiet=True)],
                ros_arguments=_priority(thread_priority), required=True)


#: SCHED_FIFO priority of the rig emulator in HIL graphs (``rig_emulator_node``).
EMULATOR_PRIORITY = 60


def tracker_node(*, extra_params: Sequence[str | Path] = (), sim_time: bool = False,
                 quiet: bool = False, thread_priority: int = 0) -> Node:
    """The vision tracker (centroid, eq. 5)."""
    return Node('pantilt_vision', 'tracker', name='tracker',
                parameters=node_parameters('tracker', extra_params, quiet=quiet),
                ros_arguments=_sim_time(sim_time) + _priority(thread_priority), required=True)


def private_state_file() -> Path:
    """A controller state file in a folder of this process only (mode 0700), removed when it exits.

    The state is a pickle, read by the next controller: it must not be a path another user could write.
    """
    folder = Path(tempfile.mkdtemp(prefix='pantilt-controller-state-'))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder / 'controller_state.pkl'


def controller_node(*, controller: str | None = None, extra_params: Sequence[str | Path] = (),
                    sim_time: bool = False, quiet: bool = False, thread_priority: int = 0,
                    state_file: str | Path | None = None) -> Node:
    """The controller (``controller:=asc|avc|off``; None keeps the params file's choice).

    ``state_file``: where the ASC saves its adapted state for a restarted controller to go on from (the
    node's ``state_file``; None leaves it off).

    Raises:
        LaunchError: On an unknown controller type, or a thread priority outside 0..99.
    """
    args = _sim_time(sim_time) + _priority(thread_priority)
    if state_file is not None:
        args += ['-p', f'state_file:={state_file}']
    if controller is not None:
        if controller not in CONTROLLERS:
            raise LaunchError(f"controller: '{controller}' must be one of {', '.join(CONTROLLERS)}")
        # a bare `off` reaches the node as the YAML bool false, which the node reads as 'off'
        args += ['-p', f'controller:={controller}']
    return Node('pantilt_control', 'controller', name='controller',
                parameters=node_parameters('controller', extra_params, quiet=quiet),
                ros_arguments=args, required=True)


#: The node classes the vision/control container constructs, in order.
VISION_CONTROL_CLASSES = ('pantilt_vision.tracker_node:TrackerNode',
                          'pantilt_control.controller_node:ControllerNode')


def vision_control_container(tracker: Node, controller: Node, intra_process: bool = True) -> Node:
    """The tracker and the controller in one process (``pantilt_runtime container``), names kept.

    One cross-process hop and one process fewer on the image → command path (docs/latency.md); with
    ``intra_process`` the tracker's found flag and angles are handed to the controller in the process
    (``pantilt_runtime.intra``), without it they go through DDS only. Their parameter files must be keyed
    by node name (``ros2_ws/config/*.yaml`` are), since every file reaches both nodes; the ``-p``
    arguments of both go to both (each node ignores the other's).
    """
    arguments = [a for cls in VISION_CONTROL_CLASSES for a in ('--node', cls)]
    if not intra_process:
        arguments.append('--no-intra-process')
    pairs = list(zip(tracker.ros_arguments[::2], tracker.ros_arguments[1::2]))
    pairs += [p for p in zip(controller.ros_arguments[::2], controller.ros_arguments[1::2]) if p not in pairs]
    ros_arguments = [a for pair in pairs for a in pair]
    return Node('pantilt_runtime', 'container', name=None, arguments=arguments,
                parameters=(*tracker.parameters, *controller.parameters), ros_arguments=ros_arguments,
                required=True, output=tracker.output)


#: The Foxglove bridge's default port: ``ws://127.0.0.1:8765`` (Foxglove's own default).
FOXGLOVE_PORT = 8765


def foxglove_bridge_node(*, port: int = FOXGLOVE_PORT, host: str = '127.0.0.1', sim_time: bool = False,
                         output: str = 'prefix') -> Node:
    """The Foxglove bridge (``pantilt_tools foxglove_bridge``): the graph live in Foxglove at ``ws://host:port``.

    Not required: a bridge that cannot start (its port taken) says why in one line and the loop runs on.
    It stays on the default scheduler (no ``thread_priority``): it must never take the CPU from the loop.
    ``sim_time``: its log times follow ``/clock`` like the other nodes' stamps.
    """
    return Node('pantilt_tools', 'foxglove_bridge', name='foxglove_bridge',
                parameters=node_parameters('foxglove_bridge', quiet=True),
                ros_arguments=[*_sim_time(sim_time), '-p', f'host:={host}', '-p', f'port:={port}'],
                required=False, output=output)


def _port(text: str) -> int:
    """A TCP port, 1..65535 (argparse type)."""
    import argparse
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r}: not a port number') from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f'{port}: a port is in 1..65535')
    return port


def add_foxglove_argument(parser: Any) -> None:
    """Add ``--foxglove [PORT]`` (start the bridge) to an argument parser or group."""
    parser.add_argument('--foxglove', nargs='?', const=FOXGLOVE_PORT, default=None, type=_port,
                        metavar='PORT',
                        help='also start the Foxglove bridge: watch the loop live in Foxglove at '
                             f'ws://127.0.0.1:PORT (default {FOXGLOVE_PORT}) with the layout '
                             'ros2_ws/config/foxglove/pantilt.json (docs/foxglove.md)')
