"""Vision replay: the golden bag's images played into the tracker alone; its angles match ground truth.

tests/data/vision_replay (made by tests/data/regenerate.py) holds 40 frames of a simulated closed-loop
run (240x180 px, f = 300 px, pixel noise 8 gray levels, base shaken 2 deg at 0.6 Hz on yaw and pitch),
the camera info, the simulator's ground truth at 100 Hz and the tracker's angles of that run. The bag's
images and camera info are published, one at a time, into a fresh ``tracker`` node with the run's
parameters; every answer must match

- the ground truth: eq. 5 applied to the exact pinhole projection of the target for the true camera
  attitude at the image's capture stamp (x = atan((u - c_x)/f), y = atan((v - c_y)/f)), within the
  tracker's noise: the centroid error measured on this bag is 0.05 px RMS (0.15 px at most) with
  8 gray levels of pixel noise, so each frame must be within 0.25 px (0.83 mrad at f = 300 px) and the
  RMS within 0.1 px; and, to first order, yaw = pan_camera and pitch = -tilt_camera (the REP-103 signs
  of docs/architecture.md) within 5 mrad (the projection's cross-coupling at the run's 3.5 deg);
- the run's own tracker output, to rounding: the tracker is deterministic.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from pantilt_runtime.executor import LowLatencyExecutor  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from pantilt_tools.bags import BagPlayer, read_bag  # noqa: E402

DATA = Path(__file__).resolve().parent / 'data'
BAG = DATA / 'vision_replay'
PARAMS = DATA / 'tracker.params.yaml'
DOMAIN = int(os.environ.get('ROS_DOMAIN_ID', '27'))
CENTROID_TOL_PX = 0.25        # per frame: 5 sigma of the measured 0.05 px centroid noise
CENTROID_RMS_TOL_PX = 0.1
FIRST_ORDER_TOL_RAD = 5e-3     # eq. 5 vs the joint angles: cross-coupling ~ pan * tilt at 3.5 deg

tracker_node = pytest.importorskip('pantilt_vision.tracker_node')


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.fixture(scope='module')
def recorded():
    """Ground truth, camera intrinsics and the original tracker output, from the golden bag."""
    truth_t, pan, tilt, original, info = [], [], [], {}, None
    for topic, _, _, msg in read_bag(BAG):
        if topic == '/sim/ground_truth':
            names = list(msg.name)
            truth_t.append(stamp_ns(msg.header))
            pan.append(msg.position[names.index('pan_camera')])
            tilt.append(msg.position[names.index('tilt_camera')])
        elif topic == '/vision/target_angles':
            original[stamp_ns(msg.header)] = (msg.vector.x, msg.vector.y)
        elif topic == '/camera/camera_info' and info is None:
            info = msg
    return np.array(truth_t), np.array(pan), np.array(tilt), original, info


@pytest.fixture(scope='module')
def replayed():
    """Angles of a fresh tracker fed the bag's images: {image stamp ns: (x, y)}."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    tracker = tracker_node.TrackerNode(context=context, use_global_arguments=False,
                                       cli_args=['--ros-args', '--params-file', str(PARAMS)])
    peer = Node('vision_replay_test', context=context)
    answers: dict[int, tuple[float, float]] = {}

    def on_angles(msg: Vector3Stamped) -> None:
        answers[stamp_ns(msg.header)] = (msg.vector.x, msg.vector.y)

    peer.create_subscription(Vector3Stamped, '/vision/target_angles', on_angles,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    player = BagPlayer(peer, BAG, clock_hz=100.0, topics=['/camera/image_raw', '/camera/camera_info'])
    executor = LowLatencyExecutor(context=context)
    executor.add_node(tracker)
    executor.add_node(peer)

    def spin_until(condition, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.01)
        return True

    try:
        assert spin_until(lambda: all(p.get_subscription_count() > 0 for p in player.publishers().values())
                          and tracker.angles_pub.get_subscription_count() > 0)
        images = 0
        for topic, _, t_ns, data in player.messages():
            player.publish(topic, t_ns, data)
            if topic == '/camera/image_raw':
                images += 1
                assert spin_until(lambda n=images: len(answers) == n), f'no answer to image {images}'
            else:
                executor.spin_once(timeout_sec=0.01)
        yield answers
    finally:
        player.destroy()
        for node in (tracker, peer):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def test_every_image_answered_with_its_stamp(recorded, replayed) -> None:
    _, _, _, original, _ = recorded
    assert len(replayed) == 40
    assert set(replayed) == set(original)


def test_angles_match_ground_truth(recorded, replayed) -> None:
    from pantilt_hw.scene import CameraParameters, TargetScene

    truth_t, pan, tilt, _, info = recorded
    f, cx, cy = info.k[0], info.k[2], info.k[5]
    scene = TargetScene(CameraParameters(width=info.width, height=info.height, focal_px=f))
    errors_px, first_order = [], []
    for t_ns, (yaw, pitch) in sorted(replayed.items()):
        assert math.isfinite(yaw) and math.isfinite(pitch), f'target lost at {t_ns}'
        attitude = (np.interp(t_ns, truth_t, pan), np.interp(t_ns, truth_t, tilt))
        u, v = scene.project(attitude)
        expected = (math.atan((u - cx) / f), math.atan((v - cy) / f))
        errors_px.append([f * math.tan(yaw) + cx - u, f * math.tan(pitch) + cy - v])
        first_order.append([yaw - attitude[0], pitch + attitude[1]])
        assert yaw == pytest.approx(expected[0], abs=CENTROID_TOL_PX / f)
        assert pitch == pytest.approx(expected[1], abs=CENTROID_TOL_PX / f)
    errors_px = np.array(errors_px)
    assert np.max(np.abs(first_order)) < FIRST_ORDER_TOL_RAD
    # the run moved the camera: the comparison is not trivial
    assert np.ptp(pan) > 5e-3 and np.ptp(tilt) > 5e-3
    assert np.sqrt(np.mean(errors_px ** 2)) < CENTROID_RMS_TOL_PX


def test_replay_reproduces_the_runs_tracker(recorded, replayed) -> None:
    _, _, _, original, _ = recorded
    for t_ns, angles in replayed.items():
        assert angles == pytest.approx(original[t_ns], abs=1e-12)


def test_independent_readers(recorded) -> None:
    """rosbags AnyReader and the mcap reader see the same counts, types and stamps as our reader."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    ours = [(t, ty, ns) for t, ty, ns, _ in read_bag(BAG)]
    with AnyReader([BAG], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        theirs = [(c.topic, c.msgtype, ns) for c, ns, _ in reader.messages()]
        image_stamps = [reader.deserialize(raw, c.msgtype).header.stamp.sec * 10**9
                        + reader.deserialize(raw, c.msgtype).header.stamp.nanosec
                        for c, _, raw in reader.messages() if c.topic == '/camera/image_raw']
    assert theirs == ours
    _, _, _, original, _ = recorded
    assert sorted(image_stamps) == sorted(original)
    counts = {}
    for topic, _, _ in ours:
        counts[topic] = counts.get(topic, 0) + 1
    assert counts == {'/camera/image_raw': 40, '/camera/camera_info': 40, '/sim/ground_truth': 401,
                      '/vision/target_angles': 40}
    with next(BAG.glob('*.mcap')).open('rb') as stream:
        mcap = make_reader(stream)
        log = [(channel.topic, message.log_time) for _, channel, message in mcap.iter_messages()]
        schemas = {s.id: s.name for s in mcap.get_summary().schemas.values()}
        types = {c.topic: schemas[c.schema_id] for c in mcap.get_summary().channels.values()}
    assert log == [(t, ns) for t, _, ns in ours]
    assert types == {t: ty for t, ty, _ in ours}
