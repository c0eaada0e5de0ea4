"""The controller on a lossy link (issue 15): best-effort inputs, missed and late frames counted and reported.

Time is simulated (use_sim_time, a /clock publisher here); the executor is spun until each ack arrives.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from pantilt_runtime.executor import LowLatencyExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray, Header  # noqa: E402

from pantilt_control.controller_node import ControllerNode  # noqa: E402

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
#: What a lossy link's publisher may offer: a reliable subscription would match none of it.
BEST_EFFORT = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)


def _stamp(t: float) -> Time:
    sec = math.floor(t)
    return Time(sec=sec, nanosec=round((t - sec) * 1e9))


class Rig:
    """Clock, joint states, found flag and angles (best effort), and the controller's acks."""

    def __init__(self, context) -> None:
        overrides = {'use_sim_time': True, 'controller': 'asc', 'input_timeout_s': 0.5}
        self.node = ControllerNode(context=context,
                                   parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.peer = rclpy.create_node('lossy_rig', context=context)
        self.executor = LowLatencyExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.clock = self.peer.create_publisher(Clock, '/clock', RELIABLE)
        self.js = self.peer.create_publisher(JointState, '/pantilt/joint_states', BEST_EFFORT)
        self.found = self.peer.create_publisher(Bool, '/vision/target_found', BEST_EFFORT)
        self.angles = self.peer.create_publisher(Vector3Stamped, '/vision/target_angles', BEST_EFFORT)
        self.acks: list[tuple[str, float]] = []
        self.efforts: list[np.ndarray] = []
        self.peer.create_subscription(Float64MultiArray, '/pantilt/effort_command',
                                      lambda m: self.efforts.append(np.array(m.data)), RELIABLE)
        self.peer.create_subscription(
            Header, '/control/processed',
            lambda m: self.acks.append((m.frame_id, m.stamp.sec + m.stamp.nanosec * 1e-9)), RELIABLE)
        self.wait(lambda: all(p.get_subscription_count() >= 1 for p in (self.js, self.found, self.angles))
                  and self.node._pub_processed.get_subscription_count() >= 1, 'discovery')
        self.set_time(0.0)

    def wait(self, condition, what: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.05)

    def set_time(self, t: float) -> None:
        self.clock.publish(Clock(clock=_stamp(t)))
        target = round(t * 1e9)
        self.wait(lambda: self.node.get_clock().now().nanoseconds == target, f'clock {t}')

    def _ack(self, publish, kind: str, t: float) -> None:
        n = len(self.acks)
        publish()
        self.wait(lambda: len(self.acks) > n, f'ack of {kind} {t}')
        assert self.acks[-1] == (kind, pytest.approx(t))

    def joint_states(self, t_from: float, t_to: float) -> None:
        """Joint states every 10 ms from t_from to t_to (s), the clock following them."""
        for k in range(round((t_to - t_from) * 100) + 1):
            ti = round(t_from + 0.01 * k, 6)
            self.set_time(ti)
            msg = JointState(name=['pan', 'tilt'], position=[0.0, 0.0], velocity=[0.0, 0.0])
            msg.header.stamp = _stamp(ti)
            self._ack(lambda m=msg: self.js.publish(m), 'joint_states', ti)

    def frame(self, t: float, *, received_at: float | None = None, offset: float = 0.0,
              error: float = 0.01, joint_states: bool = True) -> None:
        """Ten joint states up to t, then the frame captured at t, handled at ``received_at`` (default t).

        ``offset``: every input is handled this long after its stamp (the stamps' clock behind the node's).
        """
        for i in range(10 if joint_states else 0):
            ti = round(t - 0.1 + 0.01 * (i + 1), 6)
            self.set_time(ti + offset)
            msg = JointState(name=['pan', 'tilt'], position=[0.0, 0.0], velocity=[0.0, 0.0])
            msg.header.stamp = _stamp(ti)
            self._ack(lambda m=msg: self.js.publish(m), 'joint_states', ti)
        if received_at is not None:       # the joint states kept coming meanwhile
            self.set_time(received_at)
            msg = JointState(name=['pan', 'tilt'], position=[0.0, 0.0], velocity=[0.0, 0.0])
            msg.header.stamp = _stamp(received_at)
            self._ack(lambda: self.js.publish(msg), 'joint_states', received_at)
        self.found.publish(Bool(data=True))
        self.wait(lambda: self.node._found_flag is True, 'found flag')
        angles = Vector3Stamped()
        angles.header.stamp = _stamp(t)
        angles.vector.x, angles.vector.y = error, -error
        self._ack(lambda: self.angles.publish(angles), 'image', t)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.remove_node(self.peer)
        self.peer.destroy_node()
        self.node.destroy_node()
        self.executor.shutdown()


@pytest.fixture
def rig():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    r = Rig(ctx)
    yield r
    r.close()
    rclpy.shutdown(context=ctx)


def _status(node: ControllerNode) -> tuple[int, str, dict[str, str]]:
    status = node.diagnostics()
    level = int.from_bytes(status.level, 'little') if isinstance(status.level, bytes) else int(status.level)
    return level, status.message, {kv.key: kv.value for kv in status.values}


def test_best_effort_publishers_reach_the_controller_and_a_missed_frame_is_reported(rig) -> None:
    for t in (0.1, 0.2, 0.3):
        rig.frame(t)
    level, message, values = _status(rig.node)
    assert level == int.from_bytes(DiagnosticStatus.OK, 'little')
    assert values['missed_frames'] == '0' and values['vision_loss_ratio'] == '0.0'
    rig.frame(0.5)                       # the frame of 0.4 s never came
    rig.frame(0.6)
    level, message, values = _status(rig.node)
    assert rig.node.counts['missed_frames'] == 1
    assert level == int.from_bytes(DiagnosticStatus.WARN, 'little')
    assert message == 'running: 1 of 3 vision samples lost or late in ' + message.rsplit(' in ', 1)[1]
    assert float(values['vision_loss_ratio']) == pytest.approx(1 / 3, abs=1e-4)
    rig.frame(0.7)
    level, message, values = _status(rig.node)     # a period without loss: OK again
    assert level == int.from_bytes(DiagnosticStatus.OK, 'little') and message == 'running'


def test_a_frame_older_than_the_input_timeout_on_arrival_is_not_fed_to_the_law(rig) -> None:
    rig.frame(0.1)
    rig.frame(0.2)
    samples = rig.node.law.samples
    rig.frame(0.3, received_at=0.3 + 0.6)            # held up 0.6 s on the way (timeout 0.5 s)
    assert rig.node.counts['late_frames'] == 1
    assert rig.node.law.samples == samples
    level, message, values = _status(rig.node)
    # the late frame did not count as vision: none usable for 0.7 s, more than the input timeout
    assert level == int.from_bytes(DiagnosticStatus.WARN, 'little') and message == 'vision_stale'
    assert float(values['vision_loss_ratio']) > 0.0
    rig.frame(1.0)                                     # on time again: fed
    assert rig.node.law.samples == samples + 1


def test_stamps_behind_the_nodes_clock_by_a_constant_are_not_late(rig) -> None:
    # a simulator whose time fell behind the wall clock at start-up, or another host's clock: every frame
    # is 0.7 s old on arrival, more than the input timeout, yet none is later than the others
    for k in range(1, 8):
        rig.frame(round(0.1 * k, 6), offset=0.7)
    assert rig.node.counts['late_frames'] == 0
    assert rig.node.law.samples == 7
    assert rig.node.state == 'running'


def test_asc_torque_goes_on_along_its_line_while_a_frame_is_overdue(rig) -> None:
    result = rig.node.set_parameters([Parameter('asc.inner_feedforward', value=False)])
    assert result[0].successful
    rig.frame(0.1, error=0.01)
    u1 = np.array(rig.node.law.estimates['u'])
    rig.frame(0.2, error=0.02)
    u2 = np.array(rig.node.law.estimates['u'])
    assert not np.allclose(u1, u2)
    rig.joint_states(0.21, 0.34)          # the frame of 0.3 s is lost; until 1.5 periods, the held torque
    assert rig.node.counts['extrapolated_frames'] == 0
    assert not np.allclose(rig.efforts[-1], u2 + (u2 - u1))
    rig.joint_states(0.35, 0.39)          # 1.5 periods overdue: one period along the line
    assert rig.node.counts['extrapolated_frames'] == 1
    np.testing.assert_allclose(rig.efforts[-1], u2 + (u2 - u1), rtol=1e-9)
    rig.joint_states(0.40, 0.40)
    rig.frame(0.4, error=0.02, joint_states=False)   # the next frame: the law's own torque again
    assert rig.node.counts['missed_frames'] == 1
    rig.joint_states(0.41, 0.44)
    assert rig.node.counts['extrapolated_frames'] == 1
    assert not np.allclose(rig.efforts[-1], u2 + (u2 - u1))
    rig.joint_states(0.45, 0.75)          # frames lost for good: two periods on the line at most, then held
    assert rig.node.counts['extrapolated_frames'] == 3


def test_asc_with_inner_feedforward_follows_its_basis_while_a_frame_is_overdue(rig) -> None:
    """The default: no line; the law's inner_command (the d̂ term along the basis) for every joint state."""
    assert rig.node.law.params.inner_feedforward
    rig.frame(0.1, error=0.01)
    rig.frame(0.2, error=0.02)
    rig.joint_states(0.21, 0.39)          # the frame of 0.3 s is lost
    assert rig.node.counts['extrapolated_frames'] == 0
    expected = rig.node.law.inner_command(0.39, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(rig.efforts[-1], expected, rtol=1e-9)
