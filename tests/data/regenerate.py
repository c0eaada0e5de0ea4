#!/usr/bin/env python3
"""Regenerate the golden bags of the replay tests (tests/test_replay_*.py) from one simulated run.

    cd /work/main && source ros2_ws/setup.bash && python tests/data/regenerate.py [--frames 40]

One closed loop runs in this process, all nodes in one rclpy context on simulated time (lock-step, so
the run is deterministic and faster than real time): the ``hardware`` node (sim backend, camera reduced
to 240x180 px with f = 300 px so that 40 frames stay ~1.7 MB), the ``disturbance`` node (preset
``both-0.6``: 2 deg at 0.6 Hz on yaw and pitch), the ``tracker`` and the ``controller`` (ASC). Two bags
are recorded from the first message on (the recorder subscribes before the hardware starts):

- ``vision_replay/``: ``/camera/image_raw``, ``/camera/camera_info``, ``/sim/ground_truth`` and the
  tracker's ``/vision/target_angles`` (for reference);
- ``controller_replay/``: the controller's inputs ``/vision/target_angles``, ``/vision/target_found``,
  ``/pantilt/joint_states`` and outputs ``/pantilt/effort_command``, ``/control/processed`` (the ack
  naming the input each command answers), ``/control/u``.

The parameters each node ran with are written next to them (``*.params.yaml``, ``ros2 param dump``
format). The run is checked before anything is kept: every input the controller processed (its own
counters) has its ack and the input itself in the controller bag. Existing outputs are replaced only
with ``--force``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import rclpy
import yaml
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from pantilt_tools.bags import BagRecorder, read_bag
from pantilt_tools.launch import free_domain_id
from pantilt_tools.launch.graph import node_parameters, resolve_preset

HERE = Path(__file__).resolve().parent
CAMERA = {'camera.width': 240, 'camera.height': 180, 'camera.focal_px': 300.0}
PRESET = 'both-0.6'
VISION_TOPICS = {
    '/camera/image_raw': 'sensor_msgs/msg/Image',
    '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/sim/ground_truth': 'sensor_msgs/msg/JointState',
    '/vision/target_angles': 'geometry_msgs/msg/Vector3Stamped',
}
CONTROLLER_TOPICS = {
    '/vision/target_angles': 'geometry_msgs/msg/Vector3Stamped',
    '/vision/target_found': 'std_msgs/msg/Bool',
    '/pantilt/joint_states': 'sensor_msgs/msg/JointState',
    '/pantilt/effort_command': 'std_msgs/msg/Float64MultiArray',
    '/control/processed': 'std_msgs/msg/Header',
    '/control/u': 'std_msgs/msg/Float64MultiArray',
}


def _ros_args(files: list[Path], overrides: dict[str, object]) -> list[str]:
    args = ['--ros-args']
    for f in files:
        args += ['--params-file', str(f)]
    for name, value in overrides.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ['-p', f'{name}:={text}']
    return args


def _dump(node: Node) -> dict:
    """The node's parameters as ``ros2 param dump`` writes them (nested by dots)."""
    tree: dict = {}
    for name, param in sorted(node._parameters.items()):
        value = param.value
        if value is None:
            continue
        if not isinstance(value, (bool, int, float, str)):
            value = list(value)
        branch = tree
        parts = name.split('.')
        for part in parts[:-1]:
            branch = branch.setdefault(part, {})
        branch[parts[-1]] = value
    return {node.get_fully_qualified_name(): {'ros__parameters': tree}}


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def check_controller_bag(bag: Path, counts: dict[str, int]) -> str:
    """'' when every input the controller processed is in the bag with its ack, else the reason."""
    acks = {'image': [], 'joint_states': []}
    inputs = {'image': set(), 'joint_states': set()}
    commands = 0
    for topic, _, _, msg in read_bag(bag):
        if topic == '/control/processed':
            acks[msg.frame_id].append(_stamp_ns(msg))
        elif topic == '/vision/target_angles':
            inputs['image'].add(_stamp_ns(msg.header))
        elif topic == '/pantilt/joint_states':
            inputs['joint_states'].add(_stamp_ns(msg.header))
        elif topic == '/pantilt/effort_command':
            commands += 1
    for kind, key in (('image', 'images'), ('joint_states', 'joint_states')):
        if len(acks[kind]) != counts[key]:
            return f'{kind}: the controller processed {counts[key]}, {len(acks[kind])} acks recorded'
        missing = [s for s in acks[kind] if s not in inputs[kind]]
        if len(set(acks[kind])) != len(acks[kind]):
            return f'{kind}: duplicate acks'
        if missing:
            return f'{kind}: {len(missing)} acked inputs not recorded'
    if commands != sum(len(a) for a in acks.values()):
        return f'{commands} commands for {sum(len(a) for a in acks.values())} acks'
    return ''


def run(out_dir: Path, frames: int, timeout_s: float) -> None:
    from pantilt_control.controller_node import ControllerNode
    from pantilt_hw.hardware_node import HardwareNode, start
    from pantilt_vision.tracker_node import TrackerNode
    from stewart_disturbance.disturbance_node import DisturbanceNode

    context = Context()
    rclpy.init(context=context, domain_id=free_domain_id())
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    recorders: list[BagRecorder] = []
    try:
        sim = {'use_sim_time': True}
        recorder_node = Node('golden_recorder', context=context, cli_args=_ros_args([], sim),
                             use_global_arguments=False)
        nodes.append(recorder_node)
        qos = {'/camera/image_raw': qos_profile_sensor_data, '/camera/camera_info': qos_profile_sensor_data}
        recorders = [
            BagRecorder(recorder_node, out_dir / 'vision_replay', topics=[], topic_types=VISION_TOPICS,
                        qos_profiles=qos).start(),
            BagRecorder(recorder_node, out_dir / 'controller_replay', topics=[],
                        topic_types=CONTROLLER_TOPICS).start(),
        ]
        tracker = TrackerNode(context=context, use_global_arguments=False,
                              cli_args=_ros_args(node_parameters('tracker', quiet=True), sim))
        controller = ControllerNode(context=context, use_global_arguments=False,
                                    cli_args=_ros_args(node_parameters('controller', quiet=True),
                                                       {**sim, 'controller': 'asc'}))
        disturbance = DisturbanceNode(context=context, use_global_arguments=False, cli_args=_ros_args(
            node_parameters('disturbance', [resolve_preset(PRESET, 'disturbance')], quiet=True), sim))
        hardware = HardwareNode(context=context, use_global_arguments=False, cli_args=_ros_args(
            node_parameters('hardware', quiet=True),
            {'backend': 'sim', 'autostart': False, 'sim_time': True, 'lockstep': True,
             'lockstep_timeout_s': 5.0, 'seed': 1, **CAMERA}))
        for node in (tracker, controller, disturbance, hardware):
            nodes.append(node)
        for node in nodes:
            executor.add_node(node)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
        reason = start(hardware)
        if reason:
            raise RuntimeError(f'hardware: {reason}')
        deadline = time.monotonic() + timeout_s
        vision = recorders[0]
        while vision.message_counts.get('/camera/image_raw', 0) < frames:
            if time.monotonic() > deadline:
                raise RuntimeError(f'only {vision.message_counts} recorded in {timeout_s} s')
            executor.spin_once(timeout_sec=0.05)
        hardware.trigger_deactivate()   # no more inputs: stop the simulation, let the last ones through
        hardware.trigger_cleanup()
        quiet, last = 0, None
        drain_deadline = time.monotonic() + 10.0
        while quiet < 20 and time.monotonic() < drain_deadline:   # nothing new for 20 spins
            executor.spin_once(timeout_sec=0.02)
            now = (dict(controller._counts), [r.message_counts for r in recorders])
            quiet = quiet + 1 if now == last else 0
            last = now
        counts = dict(controller._counts)
        for recorder in recorders:
            recorder.stop()
        params = {'tracker': _dump(tracker), 'controller': _dump(controller), 'hardware': _dump(hardware),
                  'disturbance': _dump(disturbance)}
    finally:
        for recorder in recorders:
            recorder.stop()
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    reason = check_controller_bag(out_dir / 'controller_replay', counts)
    if reason:
        raise RuntimeError(f'controller bag incomplete: {reason}')
    for name, dump in params.items():
        (out_dir / f'{name}.params.yaml').write_text(
            f'# Parameters of the {name} node in the golden run (tests/data/regenerate.py)\n'
            + yaml.safe_dump(dump, sort_keys=True))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=40, help='camera frames to record (default 40)')
    parser.add_argument('--out', type=Path, default=HERE, help='output folder (default: tests/data)')
    parser.add_argument('--timeout', type=float, default=120.0, help='wall-time limit of the run, s')
    parser.add_argument('--force', action='store_true', help='replace existing golden bags')
    args = parser.parse_args(argv)
    outputs = [args.out / n for n in ('vision_replay', 'controller_replay')]
    if any(p.exists() for p in outputs) and not args.force:
        print(f'regenerate: {", ".join(str(p) for p in outputs if p.exists())} exist (use --force)',
              file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=args.out) as tmp:
        try:
            run(Path(tmp), args.frames, args.timeout)
        except RuntimeError as err:
            print(f'regenerate: {err}', file=sys.stderr)
            return 1
        for path in outputs:
            if path.exists():
                shutil.rmtree(path)
            shutil.move(str(Path(tmp) / path.name), path)
        for f in Path(tmp).glob('*.params.yaml'):
            shutil.move(str(f), args.out / f.name)
    for path in outputs:
        size = sum(f.stat().st_size for f in path.iterdir())
        print(f'regenerate: {path} ({size / 1024:.0f} KiB)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
