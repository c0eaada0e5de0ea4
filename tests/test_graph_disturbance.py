"""Graph test: ros2_ws/launch/disturbance.py over DDS, heard by an rclpy subscriber in this process."""

import itertools
import math
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

rclpy = pytest.importorskip('rclpy')
from graph_support import LaunchedScript, gone  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from pantilt_tools.launch import free_domain_id  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'ros2_ws' / 'launch' / 'disturbance.py'
RATE_HZ = 100.0
MESSAGES = 150


@pytest.fixture
def domain():
    return free_domain_id()


@pytest.fixture
def ros(domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('graph_test_disturbance', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def spin_until(executor, condition, limit_s: float) -> bool:
    deadline = time.monotonic() + limit_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return condition()


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_disturbance_topics_flow_at_the_rate_and_stop_cleanly(ros, domain):
    node, executor = ros
    base: list[MultiDOFJointTrajectory] = []
    legs: list[JointState] = []
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion', base.append, qos)
    node.create_subscription(JointState, '/stewart/leg_lengths', legs.append, qos)
    launched = LaunchedScript(SCRIPT, '--domain-id', str(domain), '-p', f'disturbance:rate_hz:={RATE_HZ}')
    try:
        ok = spin_until(executor, lambda: (len(base) >= MESSAGES and len(legs) >= MESSAGES)
                        or launched.proc.poll() is not None, 60.0)
        assert ok and launched.proc.poll() is None, launched.text
        pids = launched.pids()
        assert set(pids) == {'disturbance'}, launched.text
    finally:
        code = launched.stop()
    assert code == 0, launched.text
    assert '[launch] disturbance: exited with code 0' in launched.text
    assert gone(pids['disturbance'])

    for msgs in (base, legs):
        stamps = [stamp_s(m) for m in msgs]
        assert all(b > a for a, b in itertools.pairwise(stamps)), 'stamps not increasing'
        # The node's own stamps: the typical period is the configured one; the mean rate may sag when
        # the shared machine stalls the node's timer, but the stream must keep flowing near the rate.
        intervals = sorted(b - a for a, b in itertools.pairwise(stamps))
        assert intervals[len(intervals) // 2] == pytest.approx(1.0 / RATE_HZ, rel=0.1)
        mean_rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
        assert 0.5 * RATE_HZ < mean_rate < 1.1 * RATE_HZ
    point = base[-1].points[0]
    assert point.transforms and point.velocities and point.accelerations
    q = point.transforms[0].rotation
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-6)
    assert list(legs[-1].name) == [f'leg_{i}' for i in range(1, 7)]
    assert len(legs[-1].position) == 6 and all(0.1 < p < 2.0 for p in legs[-1].position)


def test_invalid_parameter_ends_the_launch_non_zero(domain):
    launched = LaunchedScript(SCRIPT, '--domain-id', str(domain), '-p', 'disturbance:rate_hz:=-5.0')
    code = launched.proc.wait(timeout=60)
    launched.stop()
    assert code != 0, launched.text
    assert 'required node disturbance exited with code' in launched.text
    assert all(gone(pid) for pid in launched.pids().values())
