"""Per-hop latency of a three-process image pipeline, by executor and allocator (docs/latency.md).

A source publishes 640×480 mono8 images (stamp = time of publication); relay 1 takes each as raw bytes and
publishes a ``Vector3Stamped`` with that stamp; relay 2 answers with a ``Header``; each stage records
``time.time_ns() − stamp`` on arrival. Run from a sourced shell::

    python ros2_ws/bench/bench_hops.py --executor lowlatency --frames 900
    python ros2_ws/bench/bench_hops.py --executor rclpy --malloc default

It starts the two relays as child processes in a free ROS domain and prints the medians and p99 of the
three arrivals (relay 1 = the image hop, relay 2 = two hops, source = the round trip).
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import time

import numpy as np

EXECUTORS = ('rclpy', 'lowlatency', 'bare')


def _spin(node, executor: str, seconds: float) -> None:
    end = time.monotonic() + seconds
    if executor == 'bare':       # the floor: one wait set over the subscriptions, nothing else
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        subs = list(node.subscriptions)
        ws = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, node.context.handle)
        while time.monotonic() < end:
            ws.clear_entities()
            for sub in subs:
                ws.add_subscription(sub.handle)
            ws.wait(100_000_000)
            for i, sub in enumerate(subs):
                if ws.is_ready('subscription', i):
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is not None:
                        sub.callback(taken[0])
        return
    if executor == 'lowlatency':
        from pantilt_runtime.executor import LowLatencyExecutor as Executor
    else:
        from rclpy.executors import SingleThreadedExecutor as Executor
    ex = Executor()
    ex.add_node(node)
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)


def run_stage(role: str, args: argparse.Namespace) -> None:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    if args.malloc == 'large':
        from pantilt_runtime.allocator import keep_large_buffers

        keep_large_buffers()
    rclpy.init()
    node = rclpy.create_node(f'hops_{role}')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    deltas: list[int] = []
    if role == 'relay1':
        pub = node.create_publisher(Vector3Stamped, '/hops/angles', reliable)

        def on_image(data: bytes) -> None:
            arrived = time.time_ns()
            sec, nsec = struct.unpack_from('<iI', data, 4)
            deltas.append(arrived - (sec * 10**9 + nsec))
            msg = Vector3Stamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            pub.publish(msg)

        node.create_subscription(Image, '/hops/image', on_image, qos_profile_sensor_data, raw=True)
    elif role == 'relay2':
        pub = node.create_publisher(Header, '/hops/ack', reliable)

        def on_angles(msg: Vector3Stamped) -> None:
            deltas.append(time.time_ns() - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec))
            pub.publish(msg.header)

        node.create_subscription(Vector3Stamped, '/hops/angles', on_angles, reliable)
    _spin(node, args.executor, args.frames / args.rate_hz + 6.0)
    _report(role, deltas)


def _report(role: str, deltas: list[int]) -> None:
    d = np.asarray(deltas[10:], dtype=float) / 1e6
    if d.size:
        print(f'{role:7s} n={d.size:4d} median {np.median(d):6.2f} ms  p99 {np.percentile(d, 99):6.2f} ms',
              flush=True)


def run_source(args: argparse.Namespace) -> None:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image
    from std_msgs.msg import Header

    from pantilt_runtime import cdr

    if args.malloc == 'large':
        from pantilt_runtime.allocator import keep_large_buffers

        keep_large_buffers()
    rclpy.init()
    node = rclpy.create_node('hops_source')
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Image, '/hops/image', qos_profile_sensor_data)
    deltas: list[int] = []
    def on_ack(h: Header) -> None:
        deltas.append(time.time_ns() - (h.stamp.sec * 10**9 + h.stamp.nanosec))

    node.create_subscription(Header, '/hops/ack', on_ack, reliable)
    pixels = np.zeros((480, 640), np.uint8).tobytes()
    image = Image(height=480, width=640, encoding='mono8', step=640)

    def tick() -> None:
        sec, nsec = divmod(time.time_ns(), 10**9)
        if args.raw_publish:
            pub.publish(cdr.image(sec, nsec, '', 480, 640, 'mono8', False, 640, pixels))
        else:
            image.header.stamp.sec, image.header.stamp.nanosec = sec, nsec
            image.data = pixels
            pub.publish(image)

    while pub.get_subscription_count() < 1:
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(1.0)
    node.create_timer(1.0 / args.rate_hz, tick)
    end = time.monotonic() + args.frames / args.rate_hz + 3.0
    while time.monotonic() < end and len(deltas) < args.frames:
        rclpy.spin_once(node, timeout_sec=0.1)
    _report('source', deltas)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--executor', choices=EXECUTORS, default='lowlatency', help='what the relays spin')
    parser.add_argument('--malloc', choices=('large', 'default'), default='large',
                        help="'large': pantilt_runtime.allocator.keep_large_buffers() in every process")
    parser.add_argument('--raw-publish', action='store_true', help='the source publishes CDR bytes')
    parser.add_argument('--frames', type=int, default=900)
    parser.add_argument('--rate-hz', type=float, default=100.0)
    parser.add_argument('--role', choices=('relay1', 'relay2'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        run_stage(args.role, args)
        return 0
    if 'ROS_DOMAIN_ID' not in os.environ:
        from pantilt_tools.launch import free_domain_id

        os.environ['ROS_DOMAIN_ID'] = str(free_domain_id())
    relays = [subprocess.Popen([sys.executable, __file__, *sys.argv[1:], '--role', role])
              for role in ('relay1', 'relay2')]
    try:
        run_source(args)
    finally:
        for proc in relays:
            proc.wait(timeout=args.frames / args.rate_hz + 30.0)
    return 0


if __name__ == '__main__':
    sys.exit(main())
