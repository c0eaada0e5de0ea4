"""Node tests of pantilt_vision.tracker_node in one process, over DDS, with a deterministic executor."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from pantilt_runtime.executor import LowLatencyExecutor
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Bool

from pantilt_vision.synthetic import encode, render_disc
from pantilt_vision.tracker_node import TrackerNode

W, H = 640, 480
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


class Harness:
    """A camera stand-in and a listener of every tracker output, spun with the tracker node."""

    def __init__(self, context: Context, overrides: list[Parameter]) -> None:
        self.context = context
        self.tracker = TrackerNode(context=context, parameter_overrides=overrides)
        self.peer = Node('tracker_test_peer', context=context)
        self.image_pub = self.peer.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
        self.info_pub = self.peer.create_publisher(CameraInfo, '/camera/camera_info', qos_profile_sensor_data)
        self.clock_pub = self.peer.create_publisher(Clock, '/clock', RELIABLE)
        self.found: list[Bool] = []
        self.angles: list[Vector3Stamped] = []
        self.centroids: list[PointStamped] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.debug: list[Image] = []
        self.peer.create_subscription(Bool, '/vision/target_found', self.found.append, RELIABLE)
        self.peer.create_subscription(Vector3Stamped, '/vision/target_angles', self.angles.append, RELIABLE)
        self.peer.create_subscription(PointStamped, '/vision/centroid', self.centroids.append, RELIABLE)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, RELIABLE)
        self.executor = LowLatencyExecutor(context=context)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.peer)
        self.spin_until(lambda: self.image_pub.get_subscription_count() > 0
                        and self.tracker.angles_pub.get_subscription_count() > 0
                        and self.tracker.centroid_pub.get_subscription_count() > 0
                        and self.tracker.found_pub.get_subscription_count() > 0)

    def spin_until(self, condition, limit_s: float = 10.0) -> None:
        deadline = time.monotonic() + limit_s
        while not condition():
            assert time.monotonic() < deadline, 'condition not reached'
            self.executor.spin_once(timeout_sec=0.05)

    def image(self, pixels: np.ndarray, sec: int, nanosec: int = 0, encoding: str = 'mono8', pad: int = 0,
              frame_id: str = 'camera_optical') -> Image:
        data, step = encode(pixels, encoding, pad)
        msg = Image(height=pixels.shape[0], width=pixels.shape[1], encoding=encoding, step=step)
        msg.header.stamp = TimeMsg(sec=sec, nanosec=nanosec)
        msg.header.frame_id = frame_id
        msg.data = data
        return msg

    def send(self, msg: Image) -> None:
        """Publish one image and spin until its three outputs arrived."""
        count = len(self.centroids)
        self.image_pub.publish(msg)
        self.spin_until(lambda: len(self.centroids) > count and len(self.angles) > count
                        and len(self.found) > count)

    def close(self) -> None:
        self.executor.shutdown()
        self.tracker.destroy_node()
        self.peer.destroy_node()


@pytest.fixture
def make_harness():
    made: list[tuple[Harness, Context]] = []

    def make(**overrides) -> Harness:
        context = Context()
        rclpy.init(context=context)
        harness = Harness(context, [Parameter(k, value=v) for k, v in overrides.items()])
        made.append((harness, context))
        return harness

    yield make
    for harness, context in made:
        harness.close()
        rclpy.try_shutdown(context=context)


def stamp_of(msg) -> tuple[int, int]:
    return msg.header.stamp.sec, msg.header.stamp.nanosec


def test_outputs_carry_the_image_stamp_and_follow_found_lost_found(make_harness):
    h = make_harness()
    frames = [(render_disc(400.25, 180.5, 15.0), True), (np.full((H, W), 235, np.uint8), False),
              (render_disc(250.75, 300.25, 15.0), True)]
    for k, (pixels, _) in enumerate(frames):
        h.send(h.image(pixels, sec=100 + k, nanosec=123456789, frame_id=f'cam{k}'))
    assert [f.data for f in h.found] == [found for _, found in frames]
    assert [stamp_of(a) for a in h.angles] == [(100 + k, 123456789) for k in range(3)]
    assert [stamp_of(c) for c in h.centroids] == [(100 + k, 123456789) for k in range(3)]
    assert [a.header.frame_id for a in h.angles] == ['cam0', 'cam1', 'cam2']
    cx, cy, f = (W - 1) / 2, (H - 1) / 2, 800.0        # parameter fallback: image centre, focal_px
    first, lost, last = h.angles
    assert first.vector.x == pytest.approx(math.atan((400.25 - cx) / f), abs=0.05 / f)
    assert first.vector.y == pytest.approx(math.atan((180.5 - cy) / f), abs=0.05 / f)
    assert math.isnan(lost.vector.x) and math.isnan(lost.vector.y)
    assert last.vector.x == pytest.approx(math.atan((250.75 - cx) / f), abs=0.05 / f)
    assert h.centroids[0].point.x == pytest.approx(400.25 - cx, abs=0.05)
    assert h.centroids[0].point.y == pytest.approx(180.5 - cy, abs=0.05)
    assert h.centroids[0].point.z == pytest.approx(math.pi * 225, rel=0.01)
    assert math.isnan(h.centroids[1].point.x) and h.centroids[1].point.z == 0.0
    assert h.tracker.frames == 3 and h.tracker.found_frames == 2


def test_trace_marks_each_image_when_tracing_is_on(make_harness, monkeypatch, tmp_path):
    from pantilt_runtime import trace

    monkeypatch.setenv(trace.ENV, str(tmp_path))
    h = make_harness()
    before = time.monotonic_ns()
    h.send(h.image(render_disc(400.0, 180.0, 15.0), sec=7, nanosec=5))
    h.tracker._trace.close()
    marks = trace.read_traces(tmp_path)
    key = 7 * 1_000_000_000 + 5
    assert before < marks['image_received'][key] <= marks['angles_published'][key] < time.monotonic_ns()


@pytest.mark.parametrize('encoding', ['bgr8', 'rgb8', 'mono16'])
def test_colour_and_16_bit_images_with_padded_rows(make_harness, encoding):
    h = make_harness()
    h.send(h.image(render_disc(300.5, 200.25, 12.0), sec=5, encoding=encoding, pad=5))
    assert h.found[-1].data
    assert h.centroids[-1].point.x == pytest.approx(300.5 - (W - 1) / 2, abs=0.05)


def test_malformed_images_are_dropped_and_counted(make_harness):
    h = make_harness(diagnostics_period_s=0.05)
    bad = h.image(render_disc(300.0, 200.0, 12.0), sec=1)
    bad.step = W - 1                                           # data no longer step x height
    short = h.image(render_disc(300.0, 200.0, 12.0), sec=2)
    short.data = bytes(short.data)[:-10]
    wrong = h.image(render_disc(300.0, 200.0, 12.0), sec=3)
    wrong.encoding = 'yuv422'
    empty = Image(height=0, width=0, encoding='mono8', step=0)
    for msg in (bad, short, wrong, empty):
        h.image_pub.publish(msg)
    h.spin_until(lambda: h.tracker.invalid_images == 4)
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=4))     # the stream goes on
    assert [stamp_of(a) for a in h.angles] == [(4, 0)]
    assert len(h.found) == 1 and len(h.centroids) == 1
    assert 'unsupported encoding' in h.tracker.last_invalid_reason or 'empty' in h.tracker.last_invalid_reason

    def reported() -> bool:
        for array in h.diagnostics:
            values = {kv.key: kv.value for kv in array.status[0].values}
            if values.get('invalid_images') == '4' and values.get('frames') == '1':
                return True
        return False
    h.spin_until(reported)


def test_bytes_that_are_no_image_are_dropped_and_counted(make_harness):
    h = make_harness()
    good = serialize_message(h.image(render_disc(300.0, 200.0, 12.0), sec=1))
    for data in (good[:40], good[:-100], b'\x01\x00\x00\x00' + good[4:]):   # truncated; big-endian CDR
        h.image_pub.publish(data)                                   # raw bytes onto the image topic
    h.spin_until(lambda: h.tracker.invalid_images == 3)
    assert 'sensor_msgs/Image' in h.tracker.last_invalid_reason
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=2))        # the stream goes on
    assert [stamp_of(a) for a in h.angles] == [(2, 0)]


def test_camera_info_is_read_again_only_when_more_than_its_stamp_changed(make_harness, monkeypatch):
    from pantilt_vision import tracker_node

    h = make_harness()
    reads: list[float] = []
    real = tracker_node.deserialize_message
    monkeypatch.setattr(tracker_node, 'deserialize_message',
                        lambda data, kind: reads.append(1) or real(data, kind))
    info = CameraInfo(width=W, height=H)
    info.k = [1000.0, 0.0, 320.0, 0.0, 900.0, 240.0, 0.0, 0.0, 1.0]
    for k in range(3):                                # the same calibration, a new stamp each time
        info.header.stamp.sec = k
        h.info_pub.publish(info)
        h.send(h.image(render_disc(350.0, 260.0, 12.0), sec=10 + k))
    assert len(reads) == 1 and h.tracker._camera_k[:2] == (1000.0, 900.0)
    info.k = [800.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0]
    h.info_pub.publish(info)                          # a new calibration is read
    h.spin_until(lambda: h.tracker._camera_k[:2] == (800.0, 700.0))
    h.info_pub.publish(b'\x00\x01\x00\x00' + bytes(20))   # bytes that are no CameraInfo
    h.spin_until(lambda: h.tracker.invalid_camera_info == 1)
    assert 'not a CameraInfo' in h.tracker.last_invalid_reason
    assert len(reads) == 3
    info.k = [math.nan, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0]
    for k in range(2):                                # invalid, twice: read once, counted twice
        info.header.stamp.sec = 100 + k
        h.info_pub.publish(info)
        h.spin_until(lambda k=k: h.tracker.invalid_camera_info == 2 + k)
    assert len(reads) == 4 and h.tracker._camera_k is None


def test_camera_info_intrinsics_take_over_from_the_parameters(make_harness):
    h = make_harness(focal_px=500.0, principal_point=[300.0, 200.0])
    h.send(h.image(render_disc(350.0, 260.0, 12.0), sec=1))
    assert h.angles[-1].vector.x == pytest.approx(math.atan(50.0 / 500.0), abs=1e-4)
    assert h.angles[-1].vector.y == pytest.approx(math.atan(60.0 / 500.0), abs=1e-4)
    info = CameraInfo(width=W, height=H)
    info.k = [1000.0, 0.0, 320.0, 0.0, 900.0, 240.0, 0.0, 0.0, 1.0]
    h.info_pub.publish(info)
    h.spin_until(lambda: h.tracker._camera_k is not None)
    h.send(h.image(render_disc(350.0, 260.0, 12.0), sec=2))
    assert h.angles[-1].vector.x == pytest.approx(math.atan(30.0 / 1000.0), abs=1e-4)
    assert h.angles[-1].vector.y == pytest.approx(math.atan(20.0 / 900.0), abs=1e-4)
    bad = CameraInfo(width=W, height=H)
    bad.k = [math.nan, 0.0, 320.0, 0.0, 900.0, 240.0, 0.0, 0.0, 1.0]
    h.info_pub.publish(bad)
    h.spin_until(lambda: h.tracker.invalid_camera_info == 1)
    h.send(h.image(render_disc(350.0, 260.0, 12.0), sec=3))           # back on the parameters
    assert h.angles[-1].vector.x == pytest.approx(math.atan(50.0 / 500.0), abs=1e-4)
    h.info_pub.publish(info)
    h.spin_until(lambda: h.tracker._camera_k is not None)
    h.info_pub.publish(CameraInfo(width=W, height=H))                   # all-zero K: uncalibrated
    h.spin_until(lambda: h.tracker._camera_k is None)
    assert h.tracker.invalid_camera_info == 1                           # ignored, not counted
    h.info_pub.publish(info)
    h.spin_until(lambda: h.tracker._camera_k is not None)
    h.send(h.image(render_disc(350.0, 260.0, 12.0)[:400, :600], sec=4))  # other size: parameters
    assert h.angles[-1].vector.x == pytest.approx(math.atan(50.0 / 500.0), abs=1e-4)


def test_parameter_sets_are_checked_and_applied(make_harness):
    h = make_harness()
    node = h.tracker
    refused = node.set_parameters([Parameter('min_area_px', value=60000.0)])[0]
    assert not refused.successful and 'max_area_px' in refused.reason
    assert node.get_parameter('min_area_px').value == 20.0
    refused = node.set_parameters([Parameter('mode', value='fuzzy')])[0]
    assert not refused.successful and 'mode' in refused.reason
    refused = node.set_parameters([Parameter('threshold_level', value=300)])[0]
    assert not refused.successful
    refused = node.set_parameters([Parameter('roi_half_size_px', value=3)])[0]
    assert not refused.successful and 'roi_half_size_px' in refused.reason
    refused = node.set_parameters([Parameter('principal_point', value=[1.0, 2.0, 3.0])])[0]
    assert not refused.successful and 'principal_point' in refused.reason
    refused = node.set_parameters([Parameter('diagnostics_period_s', value=2.0)])[0]
    assert not refused.successful                                          # read-only
    together = node.set_parameters_atomically([Parameter('max_area_px', value=100.0),
                                               Parameter('min_area_px', value=50.0)])
    assert together.successful
    assert node.tracker.params.max_area_px == 100.0
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=1))              # 452 px > 100: lost
    assert not h.found[-1].data
    assert node.set_parameters([Parameter('mode', value='binary')])[0].successful
    assert node.tracker.params.mode.value == 'binary'


def test_debug_image_only_when_enabled(make_harness):
    h = make_harness()
    h.peer.create_subscription(Image, '/vision/debug_image', h.debug.append, qos_profile_sensor_data)
    h.spin_until(lambda: h.tracker.debug_pub.get_subscription_count() > 0)
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=1))
    assert node_set(h.tracker, 'publish_debug_image', True)
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=2))
    h.spin_until(lambda: len(h.debug) >= 1)
    assert [stamp_of(d) for d in h.debug] == [(2, 0)]
    assert h.debug[0].encoding == 'bgr8' and len(h.debug[0].data) == W * H * 3


def node_set(node: Node, name: str, value) -> bool:
    return node.set_parameters([Parameter(name, value=value)])[0].successful


def test_latency_in_sim_time(make_harness):
    h = make_harness(use_sim_time=True)
    clock = Clock()
    clock.clock = TimeMsg(sec=50, nanosec=250_000_000)
    h.clock_pub.publish(clock)
    h.spin_until(lambda: h.tracker.get_clock().now().nanoseconds == 50_250_000_000)
    h.send(h.image(render_disc(300.0, 200.0, 12.0), sec=50))
    assert list(h.tracker._latency_s) == [pytest.approx(0.25)]


def test_invalid_parameters_at_start_exit_non_zero_without_traceback():
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get('ROS_DOMAIN_ID', '23'))
    result = subprocess.run(
        [sys.executable, '-m', 'pantilt_vision.tracker_node', '--ros-args',
         '-p', 'min_area_px:=500.0', '-p', 'max_area_px:=100.0'],
        capture_output=True, text=True, timeout=60, env=env, check=False)
    assert result.returncode == 1
    assert 'max_area_px' in result.stderr + result.stdout
    assert 'Traceback' not in result.stderr


def test_the_workspace_parameter_file_loads():
    path = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'ros2_ws', 'config', 'tracker.yaml')
    context = Context()
    rclpy.init(args=['--ros-args', '--params-file', os.path.abspath(path)], context=context)
    try:
        node = TrackerNode(context=context)
        try:
            with open(path, encoding='utf-8') as stream:
                values = yaml.safe_load(stream)['tracker']['ros__parameters']
            for name, value in values.items():      # rclpy ignores undeclared names: catch typos here
                assert node.has_parameter(name), name
                assert node.get_parameter(name).value == value, name
            assert node.tracker.params.mode.value == values['mode']
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
