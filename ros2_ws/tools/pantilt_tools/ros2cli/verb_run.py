"""``ros2 run PKG EXE [args...]``: an executable of a package, found through the ament index."""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess

from ament_index_python.packages import PackageNotFoundError, get_package_prefix

from .common import CliError


def add_arguments(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser('run', help='Run a package specific executable',
                            description='Run a package specific executable')
    parser.add_argument('--prefix', metavar='PREFIX',
                        help='Prefix command, which should go before the executable. Command must be '
                             "wrapped in quotes if it contains spaces (e.g. --prefix 'gdb -ex run --args').")
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument('argv', nargs=argparse.REMAINDER, help='Pass arbitrary arguments to the executable')
    parser.set_defaults(main=main)


def get_executable_path(package_name: str, executable_name: str) -> str | None:
    """``<prefix>/lib/<pkg>/<exe>`` if it exists and is executable, else None.

    Raises:
        CliError: the package is not in the ament index (ros2cli's wording).
    """
    try:
        prefix = get_package_prefix(package_name)
    except (PackageNotFoundError, ValueError):
        raise CliError(f"Package '{package_name}' not found") from None
    path = os.path.join(prefix, 'lib', package_name, executable_name)
    if os.path.isfile(path) and os.access(path, os.X_OK):
        return path
    return None


def _terminal_foreground() -> bool:
    """True when this process group is the foreground group of the controlling terminal."""
    try:
        with open('/dev/tty', 'rb') as tty:
            return os.tcgetpgrp(tty.fileno()) == os.getpgrp()
    except OSError:
        return False


def main(args: argparse.Namespace) -> int:
    path = get_executable_path(args.package_name, args.executable_name)
    if path is None:
        raise CliError('No executable found')
    cmd = (shlex.split(args.prefix) if args.prefix else []) + [path] + list(args.argv)
    # The child stays in our process group (a --prefix debugger keeps the terminal). A Ctrl-C typed on
    # the terminal reaches it directly, so SIGINT is forwarded only when it cannot have come from there
    # (no terminal, or we are not its foreground group: a launcher or `kill -INT`); SIGTERM always is.
    process = subprocess.Popen(cmd)
    previous = {}

    def forward(signum: int, _frame: object) -> None:
        if process.poll() is None:
            process.send_signal(signum)

    def on_sigint(signum: int, frame: object) -> None:
        if not _terminal_foreground():
            forward(signum, frame)

    previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, forward)
    previous[signal.SIGINT] = signal.signal(signal.SIGINT, on_sigint)
    try:
        rc = process.wait()
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return rc if rc >= 0 else 128 - rc
