"""The common command line of the launch scripts (``ros2_ws/launch/*.py``)."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Callable, Sequence

from pantilt_tools.launch.environment import DISCOVERY_RANGES
from pantilt_tools.launch.errors import LaunchError
from pantilt_tools.launch.launcher import Launch
from pantilt_tools.launch.node import Node

BuildNodes = Callable[[argparse.Namespace], list[Node]]
AddArguments = Callable[[argparse.ArgumentParser], None]
Supervise = Callable[[Launch, argparse.Namespace], int]


def parameter_override(text: str) -> tuple[str, str, str]:
    """Parse a ``node:name:=value`` override (argparse type).

    Args:
        text: The override, e.g. ``disturbance:rate_hz:=200.0``.

    Returns:
        ``(node, parameter, value)``; the value stays text, as ``-p name:=value`` takes it.

    Raises:
        argparse.ArgumentTypeError: If the text is not of that form.
    """
    head, sep, value = text.partition(':=')
    node, colon, name = head.partition(':')
    if not (sep and colon and node and name and value):
        raise argparse.ArgumentTypeError(f'{text!r}: expected node:parameter:=value')
    return node, name, value


def apply_overrides(nodes: Sequence[Node], overrides: Sequence[tuple[str, str, str]]) -> list[Node]:
    """Append ``-p name:=value`` to the ROS arguments of the nodes the overrides name.

    Args:
        nodes: The launch's nodes.
        overrides: ``(node label, parameter, value)`` triples; ``*`` as the label means every node.

    Returns:
        The nodes with their overrides (they win over the parameter files).

    Raises:
        LaunchError: If an override names no node of the launch.
    """
    labels = {n.label for n in nodes}
    for label, _, _ in overrides:
        if label != '*' and label not in labels:
            known = ', '.join(sorted(labels))
            raise LaunchError(f"-p {label}:...: no node '{label}' in this launch (nodes: {known})")
    result = []
    for node in nodes:
        extra = [a for label, name, value in overrides if label in ('*', node.label)
                 for a in ('-p', f'{name}:={value}')]
        if extra:
            node = dataclasses.replace(node, ros_arguments=(*node.ros_arguments, *extra))
        result.append(node)
    return result


def build_parser(
    description: str | None = None, add_arguments: AddArguments | None = None
) -> argparse.ArgumentParser:
    """Build the argument parser with the common options (and the script's own, if given)."""
    parser = argparse.ArgumentParser(description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    common = parser.add_argument_group('launch options')
    domain = common.add_mutually_exclusive_group()
    domain.add_argument('--domain-id', type=int, metavar='ID',
                        help='ROS_DOMAIN_ID of every node (default: inherited, now '
                             f'{os.environ.get("ROS_DOMAIN_ID") or "unset = 0"})')
    domain.add_argument('--isolated', action='store_true',
                        help='use a random ROS_DOMAIN_ID that no participant on this host uses now')
    common.add_argument('--discovery-range', choices=DISCOVERY_RANGES,
                        default=os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'LOCALHOST',
                        help='ROS_AUTOMATIC_DISCOVERY_RANGE of every node (default: %(default)s)')
    common.add_argument('-p', '--param', dest='overrides', action='append', default=[],
                        type=parameter_override, metavar='NODE:NAME:=VALUE',
                        help='override a parameter of one node (NODE "*" = all nodes); repeatable')
    common.add_argument('--sigint-timeout', type=float, default=5.0, metavar='S',
                        help='at shutdown, seconds between SIGINT and SIGTERM (default: %(default)s)')
    common.add_argument('--sigterm-timeout', type=float, default=5.0, metavar='S',
                        help='seconds between SIGTERM and SIGKILL (default: %(default)s)')
    if add_arguments is not None:
        add_arguments(parser)
    return parser


def launch_main(
    build_nodes: BuildNodes,
    add_arguments: AddArguments | None = None,
    argv: Sequence[str] | None = None,
    *,
    description: str | None = None,
    supervise: Supervise | None = None,
) -> int:
    """Run a launch script: parse the common options, build the nodes, launch, wait, shut down.

    Args:
        build_nodes: Returns the nodes from the parsed arguments.
        add_arguments: Adds the script's own arguments to the parser.
        argv: Arguments (default ``sys.argv[1:]``).
        description: ``--help`` text (default: the docstring of ``build_nodes``' module).
        supervise: Runs while the launch is up instead of ``Launch.wait()``; returns the exit code
            (the launch is shut down afterwards either way).

    Returns:
        The exit code: 0, a required node's failure status, 1 on a launch error, 2 on bad usage.
    """
    if description is None:
        module = sys.modules.get(build_nodes.__module__)
        description = module.__doc__ if module is not None else None
    parser = build_parser(description, add_arguments)
    args = parser.parse_args(argv)
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        parser.error(f'--domain-id: {args.domain_id} must be in 0..232')
    if args.sigint_timeout < 0 or args.sigterm_timeout < 0:
        parser.error('--sigint-timeout/--sigterm-timeout: must be >= 0')
    try:
        nodes = apply_overrides(build_nodes(args), args.overrides)
        launch = Launch(nodes, domain_id=args.domain_id, isolated_domain=args.isolated,
                        discovery_range=args.discovery_range, sigint_timeout_s=args.sigint_timeout,
                        sigterm_timeout_s=args.sigterm_timeout)
        launch.log(f'ROS_DOMAIN_ID={launch.env.get("ROS_DOMAIN_ID", "")} '
                   f'ROS_AUTOMATIC_DISCOVERY_RANGE={launch.env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}')
        launch.start()
    except (LaunchError, ValueError) as exc:
        print(f'{parser.prog}: error: {exc}', file=sys.stderr)
        return 1
    try:
        code = supervise(launch, args) if supervise is not None else launch.wait()
    finally:
        final = launch.shutdown()
    launch.log(f'done: {launch.reason} (exit code {code if code is not None else final})')
    return code if code is not None else final
