#!/usr/bin/env python3
"""Demo: start the disturbance node, print live what it publishes, then stop cleanly.

For --duration seconds (10 by default) prints twice a second the base yaw and pitch (degrees) from
/stewart/base_motion and the six leg lengths (m) from /stewart/leg_lengths, with the measured message
rates. Exits 1 if nothing arrived, with the node's status if it failed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from pantilt_tools.launch import Launch, Node, launch_main
from pantilt_tools.launch.graph import disturbance_node, resolve_preset

PRINT_PERIOD_S = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this script's options."""
    group = parser.add_argument_group('demo')
    group.add_argument('--duration', type=float, default=10.0, metavar='S',
                       help='how long to print, s (default: %(default)s)')
    group.add_argument('--preset', action='append', default=[], metavar='NAME',
                       help='a preset in ros2_ws/config/disturbance (e.g. yaw-0.3) or a path; repeatable')
    group.add_argument('--params-file', action='append', default=[], type=Path, metavar='FILE',
                       help='another params file for the node; repeatable')


def build_nodes(args: argparse.Namespace) -> list[Node]:
    """The disturbance node, required."""
    extra = [resolve_preset(p, 'disturbance') for p in args.preset] + list(args.params_file)
    return [disturbance_node(extra_params=extra)]


def yaw_pitch(q) -> tuple[float, float]:
    """Yaw and pitch (rad) of a quaternion, orientation = Rz(yaw)·Ry(pitch)·Rx(roll) (REP-103)."""
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))
    return yaw, pitch


def monitor(launch: Launch, args: argparse.Namespace) -> int:
    """Subscribe in this process on the launch's domain and print what flows."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = launch.env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = launch.env['FASTRTPS_DEFAULT_PROFILES_FILE']
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    rclpy.init(domain_id=launch.domain_id or 0, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('disturbance_demo_monitor')
    latest: dict[str, object] = {}
    counts = {'base': 0, 'legs': 0}

    def on_base(msg: MultiDOFJointTrajectory) -> None:
        if msg.points and msg.points[0].transforms:
            latest['base'] = msg
            counts['base'] += 1

    def on_legs(msg: JointState) -> None:
        latest['legs'] = msg
        counts['legs'] += 1

    # Best effort matches a reliable or a best-effort publisher; depth 10 for a 100 Hz stream.
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion', on_base, qos)
    node.create_subscription(JointState, '/stewart/leg_lengths', on_legs, qos)
    launch.log(f'printing /stewart/base_motion and /stewart/leg_lengths for {args.duration:g} s')
    start = time.monotonic()
    next_print = start + PRINT_PERIOD_S
    last_counts = dict(counts)
    try:
        while time.monotonic() - start < args.duration and launch.wait(0) is None:
            rclpy.spin_once(node, timeout_sec=0.02)
            now = time.monotonic()
            if now >= next_print:
                _print_line(now - start, latest, counts, last_counts, PRINT_PERIOD_S + now - next_print)
                last_counts = dict(counts)
                next_print = now + PRINT_PERIOD_S
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    code = launch.wait(0)
    if code:
        return code
    launch.log(f"received {counts['base']} base_motion and {counts['legs']} leg_lengths messages")
    return 0 if counts['base'] and counts['legs'] else 1


def _print_line(t: float, latest: dict, counts: dict, last: dict, period: float) -> None:
    base, legs = latest.get('base'), latest.get('legs')
    if base is None and legs is None:
        print(f'[demo] t={t:5.1f} s  waiting for /stewart/base_motion and /stewart/leg_lengths', flush=True)
        return
    parts = [f'[demo] t={t:5.1f} s']
    if base is not None:
        yaw, pitch = yaw_pitch(base.points[0].transforms[0].rotation)
        parts.append(f'yaw {math.degrees(yaw):+7.3f}°  pitch {math.degrees(pitch):+7.3f}°')
    if legs is not None:
        parts.append('legs [m] ' + ' '.join(f'{p:.4f}' for p in legs.position))
    rate_base = (counts['base'] - last['base']) / period
    rate_legs = (counts['legs'] - last['legs']) / period
    parts.append(f'({rate_base:.0f} / {rate_legs:.0f} Hz)')
    print('  '.join(parts), flush=True)


if __name__ == '__main__':
    sys.exit(launch_main(build_nodes, add_arguments, supervise=monitor))
