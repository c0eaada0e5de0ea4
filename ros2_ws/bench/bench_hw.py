#!/usr/bin/env python3
"""Benchmark of pantilt_hw (not a test): plant step, image render, lock-step real-time factor.

Run from a sourced shell (``source ros2_ws/setup.bash``), with your own ROS_DOMAIN_ID::

    python ros2_ws/bench/bench_hw.py [--wall-s 10]

1. plant step: ``PanTiltPlant.advance(1 ms)`` and ``set_torque_command`` (reference rig), µs per call;
2. render: ``TargetScene.render_into`` at 640×480 with the default noise, ms per frame, and the scene's
   construction (noise bank) cost;
3. the ``hardware`` node in its own process (sim_time) against a trivial controller in this process that
   answers each image (and, third run, each joint-state sample) with a zero command and the
   ``/control/processed`` ack: first free-running (no lock-step), then in lock-step; the real-time factor
   is sim time over wall time from ``/clock``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def bench_plant(n: int = 20000) -> dict[str, float]:
    from pantilt_hw.plant import PanTiltPlant, RigParameters

    plant = PanTiltPlant(RigParameters())
    plant.set_torque_command((1e-4, 1e-6))
    plant.advance(0.001)
    t0 = time.perf_counter()
    for _ in range(n):
        plant.advance(0.001)
    advance = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for i in range(n):
        plant.set_torque_command((1e-4 * (i & 1), 1e-6))
    command = (time.perf_counter() - t0) / n
    return {'advance_us': advance * 1e6, 'set_torque_command_us': command * 1e6}


def bench_render(n: int = 2000) -> dict[str, float]:
    from pantilt_hw.scene import CameraParameters, TargetScene

    t0 = time.perf_counter()
    scene = TargetScene(CameraParameters(), seed=1)
    build = time.perf_counter() - t0
    out = np.empty((480, 640), np.uint8)
    rng = np.random.default_rng(0)
    angles = rng.uniform(-0.03, 0.03, (n, 2))
    t0 = time.perf_counter()
    for a in angles:
        scene.render_into(out, a)
    render = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for a in angles[: n // 4]:
        scene.render(a)
    render_alloc = (time.perf_counter() - t0) / (n // 4)
    return {'render_into_ms': render * 1e3, 'render_ms': render_alloc * 1e3, 'scene_build_ms': build * 1e3}


def bench_lockstep(wall_s: float, joint_states: bool, lockstep: bool = True) -> dict[str, float]:
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import Float64MultiArray, Header

    cmd = [sys.executable, '-m', 'pantilt_hw.hardware_node', '--ros-args', '-p', 'sim_time:=true',
           '-p', f'lockstep:={str(lockstep).lower()}', '-p', 'lockstep_base_motion:=false',
           '-p', f'lockstep_joint_states:={str(joint_states).lower()}', '--log-level', 'warn']
    proc = subprocess.Popen(cmd, env=os.environ.copy())
    rclpy.init()
    node = Node('bench_controller')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    command = node.create_publisher(Float64MultiArray, '/pantilt/effort_command', reliable)
    ack = node.create_publisher(Header, '/control/processed', reliable)
    zero = Float64MultiArray(data=[0.0, 0.0])
    clock = {'t': None}
    counts = {'images': 0, 'joint_states': 0}

    def on_image(msg: Image) -> None:
        counts['images'] += 1
        command.publish(zero)
        ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))

    def on_joint_state(msg: JointState) -> None:
        counts['joint_states'] += 1
        if joint_states:
            command.publish(zero)
            ack.publish(Header(stamp=msg.header.stamp, frame_id='joint_states'))

    def on_clock(msg: Clock) -> None:
        clock['t'] = msg.clock.sec + msg.clock.nanosec * 1e-9

    node.create_subscription(Image, '/camera/image_raw', on_image, qos_profile_sensor_data)
    node.create_subscription(JointState, '/pantilt/joint_states', on_joint_state, reliable)
    node.create_subscription(Clock, '/clock', on_clock,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    try:
        deadline = time.monotonic() + 30.0
        while clock['t'] is None or clock['t'] < 1.0:
            rclpy.spin_once(node, timeout_sec=0.1)
            if time.monotonic() > deadline:
                raise RuntimeError('the hardware node did not start')
        t_sim0, t_wall0, images0 = clock['t'], time.monotonic(), counts['images']
        cpu0 = time.process_time()
        while time.monotonic() - t_wall0 < wall_s:
            rclpy.spin_once(node, timeout_sec=0.1)
        wall = time.monotonic() - t_wall0
        sim = clock['t'] - t_sim0
        return {'real_time_factor': sim / wall, 'sim_s': sim, 'wall_s': wall,
                'images_per_s': (counts['images'] - images0) / wall,
                'controller_cpu_s': time.process_time() - cpu0}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def main() -> int:
    """Print the three benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--wall-s', type=float, default=10.0, help='wall time per lock-step run, s')
    args = parser.parse_args()
    print('plant step:', {k: round(v, 2) for k, v in bench_plant().items()})
    print('render 640x480:', {k: round(v, 3) for k, v in bench_render().items()})
    result = bench_lockstep(args.wall_s, False, lockstep=False)
    print('sim_time free run (no lock-step):', {k: round(v, 2) for k, v in result.items()})
    for joint_states in (False, True):
        result = bench_lockstep(args.wall_s, joint_states)
        label = 'images + joint states acked' if joint_states else 'images acked'
        print(f'lock-step ({label}):', {k: round(v, 2) for k, v in result.items()})
    return 0


if __name__ == '__main__':
    sys.exit(main())
