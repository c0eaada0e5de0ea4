"""Entry point of the project's ``ros2`` command (``pantilt_tools.ros2cli.main:main``)."""

from __future__ import annotations

import argparse
import os
import sys

from . import verb_bag, verb_node, verb_param, verb_run, verb_service, verb_topic


def build_parser() -> argparse.ArgumentParser:
    """The ``ros2`` argument parser with every verb."""
    parser = argparse.ArgumentParser(
        prog='ros2', description='ros2 is an extensible command-line tool for ROS 2.',
        epilog="Call `ros2 <command> -h` for more detailed usage. (pantilt's ros2 command: "
               'a subset of ros2cli over rclpy.)')
    sub = parser.add_subparsers(title='Commands', dest='command',
                                metavar='Call `ros2 <command> -h` for more detailed usage.')
    for module in (verb_bag, verb_node, verb_param, verb_run, verb_service, verb_topic):
        module.add_arguments(sub)
    parser.set_defaults(main=lambda args: (parser.print_help(), 0)[1])
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command; errors are one line on stderr with exit code 1, never a traceback."""
    from rclpy.executors import ExternalShutdownException

    from pantilt_tools.bags import BagError

    from .common import CliError
    from .interfaces import InterfaceError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.main(args) or 0)
    except (CliError, InterfaceError, BagError) as err:
        print(str(err), file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except BrokenPipeError:
        return 0
    except Exception as err:
        if os.environ.get('PANTILT_ROS2_TRACEBACK'):
            raise
        text = str(err).strip().splitlines()
        print(f"ros2: error: {type(err).__name__}: {text[0] if text else ''}", file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
