#!/usr/bin/env python3
"""Benchmark of the pantilt_vision tracker: algorithm time and accuracy, and the node over DDS.

Part 1 (in process): ``CentroidTracker.process`` on synthetic 640×480 (and 1280×720) mono8 frames of an
anti-aliased disc (radius 20 px, the sim's target) at random sub-pixel positions with noise, per
configuration: median / p90 / p99 time per frame and the centroid error against the rendered truth.

Part 2 (over DDS): starts the ``tracker`` node in its own process, publishes 640×480 mono8 images from this
process at ``--rate`` Hz (timer-driven, prebuilt messages, stamp = publication time), and counts the
``/vision/target_angles`` that come back: frames lost, latency from the image stamp to the reception of
the angles here (two DDS hops plus the node), and the node's own receipt → publication time from its
``/diagnostics``.

Run (about 30 s of CPU with the defaults)::

    source ros2_ws/setup.bash && ROS_DOMAIN_ID=23 python ros2_ws/bench/bench_tracker.py
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from pantilt_vision.centroid import CentroidTracker, TrackerParameters
from pantilt_vision.synthetic import Screen, add_noise, render_disc


def frames(count: int, screen: Screen, noise: float, seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """``count`` renderings of a disc (r = 20 px) moving smoothly about the image centre.

    A loop of ±30 × ±20 px (the residual motion of a controlled rig) plus a random sub-pixel offset per frame.
    """
    rng = np.random.default_rng(seed)
    phase = 2.0 * np.pi * np.arange(count) / count
    truth = np.column_stack([30.0 * np.sin(phase) + rng.uniform(-0.5, 0.5, count) + (screen.width - 1) / 2,
                             20.0 * np.cos(phase) + rng.uniform(-0.5, 0.5, count) + (screen.height - 1) / 2])
    images = [add_noise(render_disc(u, v, 20.0, screen), noise, seed=seed + k) if noise else
              render_disc(u, v, 20.0, screen) for k, (u, v) in enumerate(truth)]
    return images, truth


def bench_algorithm(repeats: int) -> None:
    print('== algorithm: CentroidTracker.process per frame (perf_counter), disc r = 20 px')
    print(f'{"configuration":48s} {"median µs":>10s} {"p90 µs":>8s} {"p99 µs":>8s} {"max err px":>10s}'
          f' {"rms err px":>10s}')
    configs = [
        ('640x480 weighted, window 64 (default)', Screen(), {}),
        ('640x480 weighted, whole frame', Screen(), {'roi_half_size_px': 0}),
        ('640x480 binary, whole frame (paper)', Screen(), {'mode': 'binary', 'roi_half_size_px': 0}),
        ('640x480 binary, window 64', Screen(), {'mode': 'binary'}),
        ('640x480 weighted, otsu, window 64', Screen(), {'threshold_mode': 'otsu'}),
        ('640x480 weighted, otsu, whole frame', Screen(), {'threshold_mode': 'otsu', 'roi_half_size_px': 0}),
        ('1280x720 weighted, whole frame', Screen(width=1280, height=720), {'roi_half_size_px': 0}),
    ]
    for noise in (0.0, 3.0):
        for name, screen, params in configs:
            images, truth = frames(60, screen, noise, seed=7)
            tracker = CentroidTracker(TrackerParameters(**params))
            times, errors = [], []
            for r in range(repeats):
                for image, (u, v) in zip(images, truth):
                    start = time.perf_counter()
                    m = tracker.process(image, 800.0, 800.0, (screen.width - 1) / 2, (screen.height - 1) / 2)
                    times.append(time.perf_counter() - start)
                    if r == 0:
                        errors.append(np.hypot(m.u - u, m.v - v) if m.found else np.inf)
            t = np.array(times) * 1e6
            e = np.array(errors)
            print(f'{name + f", noise {noise:g}":48s} {np.median(t):10.1f} {np.percentile(t, 90):8.1f}'
                  f' {np.percentile(t, 99):8.1f} {e.max():10.4f} {np.sqrt(np.mean(e**2)):10.4f}')
    lost = CentroidTracker()
    blank = np.full((480, 640), 235, np.uint8)
    t = []
    for _ in range(500):
        start = time.perf_counter()
        lost.process(blank, 800.0, 800.0, 319.5, 239.5)
        t.append(time.perf_counter() - start)
    print(f'{"640x480 no target (lost)":48s} {np.median(t) * 1e6:10.1f} {np.percentile(t, 90) * 1e6:8.1f}'
          f' {np.percentile(t, 99) * 1e6:8.1f}')


def bench_node(rate: float, seconds: float, warmup_s: float, spawn: bool) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rclpy.time import Time
    from sensor_msgs.msg import Image

    print(f'\n== node over DDS: 640x480 mono8 at {rate:g} Hz for {seconds:g} s '
          f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})')
    tracker = None
    if spawn:
        tracker = subprocess.Popen([sys.executable, '-m', 'pantilt_vision.tracker_node', '--ros-args',
                                    '-p', 'diagnostics_period_s:=0.5', '--log-level', 'warn'])
    rclpy.init()
    node = Node('bench_tracker_camera')
    pub = node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    images, _ = frames(30, Screen(), 2.0, seed=11)
    messages = []
    for image in images:
        msg = Image(height=480, width=640, encoding='mono8', step=640)
        msg.header.frame_id = 'camera_optical'
        msg.data = image.tobytes()
        messages.append(msg)
    sent: dict[int, float] = {}
    latency: list[float] = []
    node_processing: list[float] = []
    node_latency: list[float] = []
    state = {'count': 0, 'measuring': False, 'received': 0}
    reports: list[tuple[int, int]] = []   # (frames the tracker processed, images sent) at each report

    def on_angles(msg: Vector3Stamped) -> None:
        stamp = Time.from_msg(msg.header.stamp).nanoseconds
        if stamp in sent:
            latency.append((node.get_clock().now().nanoseconds - stamp) * 1e-9)
            state['received'] += 1

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != 'pantilt_vision: tracker' or not state['measuring']:
                continue
            values = {kv.key: kv.value for kv in status.values}
            reports.append((int(values['frames']), state['count']))
            if values['processing_ms_median'] != 'nan':
                node_processing.append(float(values['processing_ms_median']))
                node_latency.append(float(values['latency_ms_median']))
                print(f'   node window: {values["frame_rate_hz"]} Hz, receipt->publication median '
                      f'{values["processing_ms_median"]} ms p99 {values["processing_ms_p99"]} ms, '
                      f'stamp->publication median {values["latency_ms_median"]} ms')

    def tick() -> None:
        msg = messages[state['count'] % len(messages)]
        now = node.get_clock().now()
        msg.header.stamp = now.to_msg()
        if state['measuring']:
            sent[now.nanoseconds] = time.monotonic()
        pub.publish(msg)
        state['count'] += 1

    node.create_subscription(Vector3Stamped, '/vision/target_angles', on_angles, reliable)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, reliable)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if pub.get_subscription_count() == 0:
            raise RuntimeError('the tracker did not subscribe within 30 s')
        node.create_timer(1.0 / rate, tick)
        end_warmup = time.monotonic() + warmup_s
        while time.monotonic() < end_warmup:
            executor.spin_once(timeout_sec=0.01)
        state['measuring'] = True
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        state['measuring'] = False
        drain = time.monotonic() + 1.0
        while time.monotonic() < drain:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        if tracker is not None:
            tracker.terminate()
            tracker.wait(timeout=10)
    count = len(sent)
    lat = np.array(latency) * 1e3
    period = seconds / max(count, 1)
    print(f'   sent {count} images ({count / seconds:.1f} Hz achieved, period {period * 1e3:.2f} ms), '
          f'angles received {state["received"]}, lost {count - state["received"]}')
    if len(reports) >= 2:
        processed = reports[-1][0] - reports[0][0]
        published = reports[-1][1] - reports[0][1]
        print(f'   between the first and last /diagnostics of the measured run: {published} images sent, '
              f'{processed} processed by the tracker (its frames counter; a difference within a frame or two '
              f'is images in flight)')
    if lat.size:
        print(f'   image stamp -> angles received here (2 DDS hops + node): median {np.median(lat):.3f} ms, '
              f'p90 {np.percentile(lat, 90):.3f} ms, p99 {np.percentile(lat, 99):.3f} ms, '
              f'max {lat.max():.3f} ms')
    if node_processing:
        print(f'   node receipt -> angles published, median of window medians: '
              f'{np.median(node_processing):.3f} ms; node stamp -> publication: '
              f'{np.median(node_latency):.3f} ms')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=20, help='passes over the 60 frames per configuration')
    parser.add_argument('--rate', type=float, default=120.0, help='image rate of the node run, Hz')
    parser.add_argument('--seconds', type=float, default=10.0, help='measured duration of the node run, s')
    parser.add_argument('--warmup', type=float, default=2.0, help='unmeasured start of the node run, s')
    parser.add_argument('--skip-node', action='store_true', help='only the in-process algorithm benchmark')
    parser.add_argument('--skip-algorithm', action='store_true', help='only the node benchmark')
    parser.add_argument('--external-tracker', action='store_true',
                        help='do not start a tracker process: measure one already running')
    args = parser.parse_args()
    if not args.skip_algorithm:
        bench_algorithm(args.repeats)
    if not args.skip_node:
        bench_node(args.rate, args.seconds, args.warmup, spawn=not args.external_tracker)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
