r"""``ros2 run pantilt_runtime container --node MODULE:CLASS ...``: several nodes in one process.

The rclpy counterpart of an rclcpp component container: the nodes keep their names, parameters and topics,
and all of them spin on one ``LowLatencyExecutor``. A raw message from one of them to another is handed
over in the process, right after the callback that published it (``pantilt_runtime.intra``, as rclcpp's
intra-process communication; ``--no-intra-process``: through DDS only); every message still goes to
DDS for the rest of the graph. Putting the tracker and the controller together takes one cross-process
hop and one process off the image → command path (``docs/latency.md`` §§ 6, 17)::

    ros2 run pantilt_runtime container \
        --node pantilt_vision.tracker_node:TrackerNode \
        --node pantilt_control.controller_node:ControllerNode \
        --ros-args --params-file tracker.yaml --params-file controller.yaml

Parameters files should key their parameters by node name (``tracker:``, ``controller:``): a ``/**`` file
reaches every node of the process. ``-r __node:=`` would rename them all, so it is refused.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from pantilt_runtime.main import run_node

__all__ = ['main', 'node_class']


def node_class(spec: str) -> type[Node]:
    """The Node subclass named ``module:Class``.

    Raises:
        ValueError: malformed spec, module or class not found, or not an rclpy Node.
    """
    module_name, sep, class_name = spec.partition(':')
    if not sep or not module_name or not class_name:
        raise ValueError(f'--node {spec!r}: MODULE:CLASS expected (pantilt_vision.tracker_node:TrackerNode)')
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f'--node {spec!r}: cannot import {module_name}: {exc}') from exc
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise ValueError(f'--node {spec!r}: {module_name} has no rclpy Node class {class_name!r}')
    return cls


def parse(argv: Sequence[str]) -> tuple[list[type[Node]], bool]:
    """The node classes named on the command line (ROS arguments removed first), and intra-process on.

    Raises:
        SystemExit: bad arguments (argparse's exit 2 with usage), or a node rename in the ROS arguments.
    """
    parser = argparse.ArgumentParser(
        prog='container', description='Run several pantilt nodes in one process, on one low-latency '
                                      'executor.')
    parser.add_argument('--node', action='append', required=True, metavar='MODULE:CLASS',
                        help='a node class to construct (repeat for each node, in construction order)')
    parser.add_argument('--no-intra-process', action='store_true',
                        help='messages between the nodes through DDS only (default: handed over in the '
                             'process as well, the DDS copy dropped)')
    ros_args = list(argv[argv.index('--ros-args'):]) if '--ros-args' in argv else []
    if any(a.startswith('__node:=') or a.startswith('__name:=') for a in ros_args):
        parser.error('a node rename (__node:=) would apply to every node of the process; remap topics '
                     'instead')
    args = parser.parse_args(remove_ros_args(list(argv))[1:])
    try:
        return [node_class(spec) for spec in args.node], not args.no_intra_process
    except ValueError as exc:
        parser.error(str(exc))
    raise AssertionError('unreachable')


def main(args: list[str] | None = None) -> int:
    """Construct the ``--node`` classes in order and spin them together until shutdown."""
    argv = list(sys.argv if args is None else ['container', *args])
    try:
        classes, intra = parse(argv)   # imports the nodes' modules: seconds on a loaded machine
    except KeyboardInterrupt:
        return 0                       # Ctrl-C while importing: a clean stop, as during construction

    return run_node(lambda: [cls() for cls in classes], argv, name='container',
                    what='cannot start', config_errors=(ValueError, ParameterException),
                    intra_process=intra)


if __name__ == '__main__':
    sys.exit(main())
