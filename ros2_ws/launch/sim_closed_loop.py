#!/usr/bin/env python3
"""Launch the simulated closed loop: hardware (sim backend) + tracker + controller + disturbance.

The hardware node simulates the rig of eq. 1 and renders the camera; the tracker turns images into
target angles (eq. 5); the controller (ASC, eqs. 6-25, or feedback AVC, eqs. 26-27, or off) drives
the motors; the disturbance node shakes the base. Parameters: ros2_ws/config/<node>.yaml, then the
presets and files given here, then -p NODE:NAME:=VALUE overrides.

  python ros2_ws/launch/sim_closed_loop.py --isolated --controller asc --preset yaw-0.6 --monitor
  python ros2_ws/launch/sim_closed_loop.py --sim-time --lockstep --controller avc --duration 30
  python ros2_ws/launch/sim_closed_loop.py --compose --monitor    # tracker + controller in one process
  python ros2_ws/launch/sim_closed_loop.py --controller asc --foxglove   # watch live: Foxglove at ws://127.0.0.1:8765
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

from pantilt_tools.launch import Launch, Node, launch_main
from pantilt_tools.launch.graph import (
    CONTROLLERS,
    RIG_PRIORITY_BELOW,
    add_foxglove_argument,
    controller_node,
    disturbance_node,
    foxglove_bridge_node,
    hardware_node,
    private_state_file,
    resolve_preset,
    rig_priority,
    tracker_node,
    vision_control_container,
)

MONITOR_PERIOD_S = 1.0
#: SCHED_FIFO priority of the node processes unless --thread-priority says otherwise (docs/latency.md).
DEFAULT_THREAD_PRIORITY = 50
#: With --respawn: the delay before a tracker or controller that exited is started again, s.
RESPAWN_DELAY_S = 1.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this script's options."""
    group = parser.add_argument_group('closed loop')
    group.add_argument('--controller', choices=CONTROLLERS,
                       help='controller type (default: the one in ros2_ws/config/controller.yaml)')
    group.add_argument('--controller-preset', action='append', default=[], metavar='NAME',
                       help='a preset of ros2_ws/config/controller/ (or a path); repeatable')
    group.add_argument('--preset', action='append', default=[], metavar='NAME',
                       help='a disturbance preset of ros2_ws/config/disturbance/ (e.g. yaw-0.6) or a path')
    for node in ('hardware', 'tracker', 'controller', 'disturbance'):
        group.add_argument(f'--{node}-params', action='append', default=[], type=Path, metavar='FILE',
                           help=f'another params file for the {node} node; repeatable')
    group.add_argument('--no-disturbance', action='store_true',
                       help='leave the base still (no disturbance node)')
    group.add_argument('--sim-time', action='store_true',
                       help='the hardware simulator owns time (/clock); every other node uses sim time')
    group.add_argument('--lockstep', action='store_true',
                       help='lock-step simulation (implies --sim-time): the simulator waits for each command')
    group.add_argument('--duration', type=float, default=0.0, metavar='S',
                       help='stop after S s of wall time (default 0: run until Ctrl-C)')
    group.add_argument('--thread-priority', type=int, default=DEFAULT_THREAD_PRIORITY, metavar='N',
                       help='SCHED_FIFO priority of the node processes, 1-99, or 0 for the default '
                            f'scheduler (default {DEFAULT_THREAD_PRIORITY}; the disturbance node, the test '
                            f'rig, runs {RIG_PRIORITY_BELOW} below; a node that may not use it warns and '
                            'runs on)')
    group.add_argument('--compose', action='store_true',
                       help='the tracker and the controller in one process (pantilt_runtime container), '
                            'the angles handed over in it: one hop fewer from image to command '
                            '(docs/latency.md § 17)')
    group.add_argument('--respawn', action='store_true',
                       help='the tracker and the controller (the container with --compose) are restarted '
                            f'{RESPAWN_DELAY_S:g} s after they exit instead of ending the loop; hardware and '
                            'disturbance stay required')
    group.add_argument('--controller-state', type=Path, metavar='FILE',
                       help='the ASC saves its adapted state to FILE every second and a restarted controller '
                            'goes on from it (the node\'s state_file; default with --respawn: a file in a '
                            'private temporary folder of this launch, else off)')
    group.add_argument('--monitor', action='store_true',
                       help='print once a second the rates of images, angles, commands and the latest values')
    add_foxglove_argument(group)


def build_nodes(args: argparse.Namespace) -> list[Node]:
    """The four nodes of the loop (three processes with ``--compose``), each required.

    With ``--respawn`` the tracker and the controller (the container) respawn instead of being required.

    With ``--foxglove``, the Foxglove bridge beside them (not required).
    """
    sim_time = args.sim_time or args.lockstep
    priority = args.thread_priority
    state_file = args.controller_state
    if state_file is None and args.respawn:
        state_file = private_state_file()
    nodes = [
        hardware_node(extra_params=args.hardware_params, sim_time=sim_time, lockstep=args.lockstep,
                      thread_priority=priority),
        tracker_node(extra_params=args.tracker_params, sim_time=sim_time, thread_priority=priority),
        controller_node(controller=args.controller, sim_time=sim_time,
                        extra_params=[resolve_preset(p, 'controller') for p in args.controller_preset]
                        + list(args.controller_params), thread_priority=priority,
                        state_file=state_file),
    ]
    if args.compose:
        nodes[1:3] = [vision_control_container(nodes[1], nodes[2])]
    if args.respawn:   # the tracker and the controller (or their container) come back by themselves
        nodes[1:] = [replace(n, required=False, respawn=True, respawn_delay_s=RESPAWN_DELAY_S)
                     for n in nodes[1:]]
    if not args.no_disturbance:
        extra = [resolve_preset(p, 'disturbance') for p in args.preset] + list(args.disturbance_params)
        nodes.append(disturbance_node(extra_params=extra, sim_time=sim_time,
                                      thread_priority=rig_priority(priority)))
    if args.foxglove is not None:
        nodes.append(foxglove_bridge_node(port=args.foxglove, sim_time=sim_time))
    return nodes


def supervise(launch: Launch, args: argparse.Namespace) -> int:
    """Wait for the duration (or the launch's end), printing the monitor lines if asked."""
    if not args.monitor:
        code = launch.wait(args.duration if args.duration > 0 else None)
        return code if code is not None else 0
    return _monitor(launch, args)


def _monitor(launch: Launch, args: argparse.Namespace) -> int:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = launch.env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = launch.env['FASTRTPS_DEFAULT_PROFILES_FILE']
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init(domain_id=launch.domain_id or 0, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('sim_closed_loop_monitor')
    counts = {'image': 0, 'angles': 0, 'command': 0, 'joints': 0}
    latest: dict[str, object] = {}

    def counter(key: str):
        def callback(msg) -> None:
            counts[key] += 1
            latest[key] = msg
        return callback

    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(Image, '/camera/image_raw', counter('image'), qos_profile_sensor_data, raw=True)
    node.create_subscription(Vector3Stamped, '/vision/target_angles', counter('angles'), best_effort)
    node.create_subscription(Float64MultiArray, '/pantilt/effort_command', counter('command'), best_effort)
    node.create_subscription(JointState, '/pantilt/joint_states', counter('joints'), best_effort)
    start = time.monotonic()
    next_print = start + MONITOR_PERIOD_S
    last = dict(counts)
    try:
        while launch.wait(0) is None and (args.duration <= 0 or time.monotonic() - start < args.duration):
            rclpy.spin_once(node, timeout_sec=0.05)
            now = time.monotonic()
            if now >= next_print:
                period = MONITOR_PERIOD_S + now - next_print
                rates = ' '.join(f'{k} {(counts[k] - last[k]) / period:.0f}' for k in counts)
                line = f'[monitor] t={now - start:5.1f} s  rates [Hz]: {rates}'
                angles = latest.get('angles')
                if angles is not None:
                    v = angles.vector
                    line += (f'  target yaw {math.degrees(v.x):+.3f}° pitch {math.degrees(v.y):+.3f}°'
                             if math.isfinite(v.x) else '  target lost')
                command = latest.get('command')
                if command is not None and len(command.data) == 2:
                    line += f'  torque [N·m] {command.data[0]:+.3e} {command.data[1]:+.3e}'
                print(line, flush=True)
                last = dict(counts)
                next_print = now + MONITOR_PERIOD_S
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    code = launch.wait(0)
    return code if code is not None else 0


if __name__ == '__main__':
    sys.exit(launch_main(build_nodes, add_arguments, supervise=supervise))
