#!/usr/bin/env python3
"""Launch the closed loop through the emulated Dynamixel rig: rig emulator + hardware (dynamixel) + the rest.

The rig emulator (``pantilt_hw rig_emulator``) stands in for a Dynamixel pan/tilt on a U2D2: two X-series
servos in current control answering Protocol 2.0 on a pseudo-terminal (``--link``), the mechanism they
drive, the camera on it and the base under it. The hardware node drives it with ``backend:=dynamixel``
exactly as it would drive real servos on ``/dev/ttyUSB0``; the tracker, the controller and the disturbance
node are the usual ones, everything on the wall clock. Parameters: ros2_ws/config/<node>.yaml, then
ros2_ws/config/hil/<node>.yaml (the Dynamixel rig's), then the files and -p NODE:NAME:=VALUE given here.
The hardware node starts unconfigured and is configured and activated once the bus is there.

  python ros2_ws/launch/hil.py --controller asc --preset yaw-0.5 --duration 60 --monitor
  python ros2_ws/launch/hil.py --identify ros2_ws/config/avc_secondary_path_dynamixel_xm430_10hz.yaml
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import yaml

from pantilt_tools.launch import Launch, Node, launch_main
from pantilt_tools.launch.graph import (
    CONTROLLERS,
    EMULATOR_PRIORITY,
    add_foxglove_argument,
    controller_node,
    disturbance_node,
    foxglove_bridge_node,
    hardware_node,
    node_parameters,
    resolve_preset,
    rig_emulator_node,
    rig_priority,
    tracker_node,
)
from pantilt_tools.launch.params_files import node_entries
from pantilt_tools.launch.paths import config_path

#: SCHED_FIFO priority of the node processes unless --thread-priority says otherwise: the default scheduler,
#: so that the emulator alone runs real-time (``pantilt_tools.launch.graph.rig_emulator_node``).
DEFAULT_THREAD_PRIORITY = 0
#: The disturbance node's look-ahead, s (``pantilt_tools.experiment.graph.LIVE_LOOKAHEAD_S``).
LIVE_LOOKAHEAD_S = 0.05
#: How long the hardware node's lifecycle services and the bus may take to come up, s.
START_TIMEOUT_S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this script's options."""
    group = parser.add_argument_group('closed loop on the emulated rig')
    group.add_argument('--controller', choices=CONTROLLERS,
                       help='controller type (default: the one in ros2_ws/config/controller.yaml)')
    group.add_argument('--preset', action='append', default=[], metavar='NAME',
                       help='a disturbance preset of ros2_ws/config/disturbance/ (e.g. yaw-0.5) or a path')
    group.add_argument('--no-disturbance', action='store_true', help='leave the base still')
    group.add_argument('--torque-dither', choices=('auto', 'on', 'off'), default='auto',
                       help="the hardware node's torque_dither (auto: on when the controller runs the "
                            'ASC, by --controller or its params files, whose D/A modulator it replaces; off '
                            'with the AVC and --identify; docs/hardware.md)')
    group.add_argument('--identify', type=Path, metavar='OUT.yaml',
                       help="identify the AVC's secondary path through the bus (the identify node in the "
                            "controller's place, the base still) and write the model file")
    group.add_argument('--identify-duration', type=float, default=150.0, metavar='S',
                       help='length of the identification excitation, s (default 150)')
    group.add_argument('--link', type=Path, default=None, metavar='PATH',
                       help='symlink to the emulated bus, the hardware node\'s dynamixel.port (default: a '
                            'fresh name in the temporary directory)')
    group.add_argument('--baud', type=int, default=1_000_000, help='bus rate, bit/s (default 1000000)')
    for node in ('hardware', 'tracker', 'controller', 'disturbance', 'rig_emulator'):
        group.add_argument(f'--{node.replace("_", "-")}-params', action='append', default=[], type=Path,
                           metavar='FILE', help=f'another params file for the {node} node; repeatable')
    group.add_argument('--duration', type=float, default=0.0, metavar='S',
                       help='stop after S s of wall time (default 0: run until Ctrl-C or, with --identify, '
                            'until the model is written)')
    group.add_argument('--thread-priority', type=int, default=DEFAULT_THREAD_PRIORITY, metavar='N',
                       help='SCHED_FIFO priority of the node processes (default 0: the default scheduler)')
    group.add_argument('--emulator-priority', type=int, default=EMULATOR_PRIORITY, metavar='N',
                       help=f'SCHED_FIFO priority of the rig emulator (default {EMULATOR_PRIORITY}: it '
                            'stands for hardware, its bus answers on time)')
    group.add_argument('--monitor', action='store_true',
                       help='print once a second the hardware node\'s and the emulator\'s diagnostics')
    add_foxglove_argument(group)


def _hil_config(node: str) -> list[Path]:
    path = config_path(f'hil/{node}')
    return [path] if path.is_file() else []


def build_nodes(args: argparse.Namespace) -> list[Node]:
    """The emulator, the hardware node on its bus, the tracker, the controller (or identify), the base."""
    if args.link is None:
        args.link = Path(tempfile.gettempdir()) / f'pantilt-dynamixel-{os.getpid()}'
    priority = args.thread_priority
    bridge = [foxglove_bridge_node(port=args.foxglove)] if args.foxglove is not None else []
    nodes = [
        rig_emulator_node(link=args.link, baud=args.baud, thread_priority=args.emulator_priority,
                          extra_params=[*_hil_config('rig_emulator'), *args.rig_emulator_params]),
        hardware_node(extra_params=[*_hil_config('hardware'), *args.hardware_params], backend='dynamixel',
                      thread_priority=priority),
        tracker_node(extra_params=args.tracker_params, thread_priority=priority),
    ]
    controller_files = [*_hil_config('controller'), *args.controller_params]
    dither = args.torque_dither == 'on' or (
        args.torque_dither == 'auto' and args.identify is None
        and configured_controller(args.controller, controller_files) == 'asc')
    nodes[1] = _with_arguments(nodes[1], '-p', f'dynamixel.port:={args.link}', '-p',
                               f'dynamixel.baud_rate:={args.baud}', '-p', 'autostart:=false',
                               '-p', f'torque_dither:={str(dither).lower()}')
    if args.identify is not None:
        out = args.identify.resolve()
        if out.exists():
            raise ValueError(f'--identify: {out} exists: refusing to overwrite it')
        nodes.append(Node('pantilt_control', 'identify', name='identify', required=True,
                          parameters=[*_hil_config('identify')],
                          ros_arguments=['-p', f'output:={out}', '-p',
                                         f'duration_s:={args.identify_duration}',
                                         *(['-p', f'thread_priority:={priority}'] if priority else [])]))
        return nodes + bridge
    nodes.append(controller_node(controller=args.controller, thread_priority=priority,
                                 extra_params=controller_files))
    if not args.no_disturbance:
        extra = [resolve_preset(p, 'disturbance') for p in args.preset] + list(args.disturbance_params)
        dist = disturbance_node(extra_params=extra, thread_priority=rig_priority(priority))
        # on the wall clock a short look-ahead covers the delivery (as pantilt experiment's live graphs):
        # every point of it costs the emulator a decoding at 100 Hz
        nodes.append(_with_arguments(dist, '-p', f'lookahead_s:={LIVE_LOOKAHEAD_S}'))
    return nodes + bridge


def configured_controller(controller: str | None, extra_params: list[Path]) -> str:
    """The controller type the controller node will run: ``controller``, else its params files' last word.

    The files are ros2_ws/config/controller.yaml, then ``extra_params`` (later ones win), as the node reads
    them; a file that does not set ``controller`` leaves the choice before it (the node's default: asc).
    """
    if controller is not None:
        return controller
    chosen = 'asc'
    for path in node_parameters('controller', extra_params, quiet=True):
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
        for params in node_entries(document, 'controller') if isinstance(document, dict) else ():
            if isinstance(params.get('controller'), str):
                chosen = params['controller']
    return chosen


def _with_arguments(node: Node, *arguments: str) -> Node:
    from dataclasses import replace

    return replace(node, ros_arguments=(*node.ros_arguments, *arguments))


def start_hardware(launch: Launch, link: Path) -> None:
    """Wait for the bus link, then configure and activate the hardware node through its lifecycle services.

    Raises:
        RuntimeError: the bus or the services did not come up, or a transition was refused.
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    while not link.exists():
        if launch.wait(0.05) is not None:
            raise RuntimeError(f'a node exited before the bus came up: {launch.reason}')
        if time.monotonic() > deadline:
            raise RuntimeError(f'the rig emulator made no bus at {link} within {START_TIMEOUT_S:g} s')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = launch.env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    import rclpy
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=launch.domain_id or 0,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('hil_starter', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(ChangeState, '/hardware/change_state')
        if not client.wait_for_service(timeout_sec=START_TIMEOUT_S):
            raise RuntimeError('hardware: no /hardware/change_state service')
        for transition, label in ((Transition.TRANSITION_CONFIGURE, 'configure'),
                                  (Transition.TRANSITION_ACTIVATE, 'activate')):
            request = ChangeState.Request()
            request.transition.id = transition
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=START_TIMEOUT_S)
            if not future.done() or not future.result().success:
                raise RuntimeError(f'hardware: {label} refused (see its log above)')
            launch.log(f'hardware: {label}d')
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def supervise(launch: Launch, args: argparse.Namespace) -> int:
    """Start the hardware node, then wait for the duration (or the launch's end)."""
    try:
        start_hardware(launch, args.link)
    except RuntimeError as exc:
        print(f'hil.py: error: {exc}', file=sys.stderr)
        return 1
    if args.monitor:
        return _monitor(launch, args)
    code = launch.wait(args.duration if args.duration > 0 else None)
    return code if code is not None else 0


def _monitor(launch: Launch, args: argparse.Namespace) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(domain_id=launch.domain_id or 0, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('hil_monitor')
    keys = ('cycles', 'failed cycles', 'timeouts', 'crc errors', 'last cycle time (ms)',
            'hardware error status', 'joint_states_published', 'commands_accepted', 'watchdog_trips',
            'frames_published', 'bus_replies', 'bus_dropped', 'pacing_overruns', 'gc_pause_max_ms',
            'bus_late', 'bus_late_max_ms', 'bus_poll_gap_max_ms',
            'pan_torque_nm', 'tilt_torque_nm', 'pan_watchdog_tripped', 'pan_torque_enabled', 'rig_time_s')

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if not status.name.startswith(('hardware', 'rig_emulator')):
                continue
            values = {kv.key: kv.value for kv in status.values if kv.key in keys}
            print(f'[monitor] {status.name} [{status.message}] '
                  + ' '.join(f'{k}={v}' for k, v in values.items()), flush=True)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    start = time.monotonic()
    try:
        while launch.wait(0) is None and (args.duration <= 0 or time.monotonic() - start < args.duration):
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    code = launch.wait(0)
    return code if code is not None else 0


if __name__ == '__main__':
    sys.exit(launch_main(build_nodes, add_arguments, supervise=supervise))
