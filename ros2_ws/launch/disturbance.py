#!/usr/bin/env python3
"""Launch the Stewart base-disturbance node alone.

Publishes /stewart/base_motion and /stewart/leg_lengths. Parameters: ros2_ws/config/disturbance.yaml,
then --preset / --params-file, then -p disturbance:NAME:=VALUE.

  python ros2_ws/launch/disturbance.py --isolated
  python ros2_ws/launch/disturbance.py --preset yaw-0.3 -p disturbance:rate_hz:=200.0
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pantilt_tools.launch import Node, launch_main
from pantilt_tools.launch.graph import disturbance_node, resolve_preset


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this script's options."""
    group = parser.add_argument_group('disturbance')
    group.add_argument('--preset', action='append', default=[], metavar='NAME',
                       help='a preset of ros2_ws/config/disturbance/ (e.g. yaw-0.3) or a path; repeatable')
    group.add_argument('--params-file', action='append', default=[], type=Path, metavar='FILE',
                       help='another params file for the node; repeatable')
    group.add_argument('--sim-time', action='store_true', help='use_sim_time:=true (follow /clock)')


def build_nodes(args: argparse.Namespace) -> list[Node]:
    """The disturbance node, required (the launch ends with it)."""
    extra = [resolve_preset(p, 'disturbance') for p in args.preset] + list(args.params_file)
    return [disturbance_node(extra_params=extra, sim_time=args.sim_time)]


if __name__ == '__main__':
    sys.exit(launch_main(build_nodes, add_arguments))
