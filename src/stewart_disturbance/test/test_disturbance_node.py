"""The disturbance node in one process: messages, sim-time grid, rate, services, parameters, faults.

Time is driven by a /clock publisher of the test; after each clock step the executor is spun until the
node has seen the new time, no timer of it is due any more, and every message it published has arrived
(its own publication counter), so no test depends on sleeping or on the machine's speed.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pantilt_runtime.executor import LowLatencyExecutor
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from stewart_disturbance.disturbance_node import ConfigError, DisturbanceNode, main, quaternion_from_euler
from stewart_disturbance.kinematics import StewartPlatform
from stewart_disturbance.waveforms import AXES, BaseMotion

NS = 1_000_000_000
STEP_NS = 10_000_000
YAW = AXES.index('yaw')
WALL_TIMEOUT_S = 10.0


def stamp_ns(t: Time) -> int:
    return t.sec * NS + t.nanosec


def point_pose(pt) -> np.ndarray:
    tf = pt.transforms[0]
    q = tf.rotation
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x**2 + q.y**2))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (q.w * q.y - q.z * q.x))))
    yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2))
    return np.array([tf.translation.x, tf.translation.y, tf.translation.z, roll, pitch, yaw])


def point_rate(pt) -> np.ndarray:
    v = pt.velocities[0]
    return np.array([v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z])


def point_accel(pt) -> np.ndarray:
    a = pt.accelerations[0]
    return np.array([a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y, a.angular.z])


class Harness:
    """One context, one executor, the node under test and a probe node (clock, subscribers, clients)."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = LowLatencyExecutor(context=self.context)
        self.probe = Node('probe', context=self.context)
        self.executor.add_node(self.probe)
        self.node: DisturbanceNode | None = None
        self.motion: list[MultiDOFJointTrajectory] = []
        self.legs: list[JointState] = []
        self.diagnostics: list[DiagnosticArray] = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.probe.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion', self.motion.append,
                                       qos)
        self.probe.create_subscription(JointState, '/stewart/leg_lengths', self.legs.append, qos)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, qos)
        self.clock_pub = self.probe.create_publisher(Clock, '/clock', QoSProfile(depth=10))
        self.now_ns = 0

    def start_node(self, sim_time: bool = True, **params) -> DisturbanceNode:
        overrides = [Parameter('use_sim_time', value=sim_time)]
        overrides += [Parameter(k.replace('__', '.'), value=v) for k, v in params.items()]
        self.node = DisturbanceNode(context=self.context, parameter_overrides=overrides)
        self.executor.add_node(self.node)
        if sim_time:       # wait until the node's clock subscription is matched
            self.spin_until(lambda: self.clock_pub.get_subscription_count() > 0)
        self.spin_until(lambda: self.node._pub_motion.get_subscription_count() > 0)
        return self.node

    def spin_until(self, condition, what: str = 'condition') -> None:
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def drained(self) -> bool:
        node = self.node
        return (node.get_clock().now().nanoseconds == self.now_ns
                and node._timer.time_until_next_call() > 0
                and node._diag_timer.time_until_next_call() > 0
                and len(self.motion) == node._published and len(self.legs) == node._published)

    def advance_to(self, t_ns: int) -> None:
        """Publish /clock = t_ns and process everything the node does at that time."""
        self.now_ns = t_ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(t_ns, NS)
        self.clock_pub.publish(msg)
        self.spin_until(self.drained, f'the node to process /clock {t_ns / NS:.3f} s')

    def run(self, start_ns: int, steps: int, step_ns: int = STEP_NS) -> None:
        for k in range(steps):
            self.advance_to(start_ns + k * step_ns)

    def call(self, service: str, timeout: float = WALL_TIMEOUT_S) -> Trigger.Response:
        client = self.probe.create_client(Trigger, service)
        try:
            self.spin_until(lambda: client.service_is_ready(), f'service {service}')
            future = client.call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), f'{service} did not answer'
            return future.result()
        finally:
            self.probe.destroy_client(client)

    def close(self) -> None:
        for n in (self.node, self.probe):
            if n is not None:
                self.executor.remove_node(n)
                n.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros():
    h = Harness()
    yield h
    h.close()


TONE = {'yaw__amplitudes_deg': [2.0], 'yaw__frequencies_hz': [0.6], 'yaw__phases_deg': [30.0],
        'pitch__amplitudes_deg': [2.0, 2.0], 'pitch__frequencies_hz': [0.4, 0.6],
        'ramp_in_s': 0.3, 'ramp_out_s': 0.5}


def expected_motion(**overrides) -> BaseMotion:
    p = {**TONE, **overrides}
    cfg = {'ramp_in_s': p['ramp_in_s'], 'ramp_out_s': p['ramp_out_s']}
    for axis in ('yaw', 'pitch'):
        amps = p.get(f'{axis}__amplitudes_deg', [])
        phases = p.get(f'{axis}__phases_deg') or [0.0] * len(amps)
        cfg[axis] = [{'amplitude_deg': a, 'frequency_hz': f, 'phase_deg': ph}
                     for a, f, ph in zip(amps, p[f'{axis}__frequencies_hz'], phases)]
    return BaseMotion.from_config(cfg)


def test_sim_time_messages_sit_on_the_grid_and_describe_the_motion(ros):
    ros.start_node(**TONE)
    # the clock ticks 10 ms but 3 ms off the grid: every stamp still lands on the 10 ms grid
    start = 7 * NS + 3_000_000
    ros.run(start, 60)
    assert len(ros.motion) == 60
    stamps = [stamp_ns(m.header.stamp) for m in ros.motion]
    assert stamps == [7 * NS + k * STEP_NS for k in range(60)]
    assert [stamp_ns(m.header.stamp) for m in ros.legs] == stamps
    motion = expected_motion()
    platform = StewartPlatform()
    t0 = stamps[0]                                   # autostart: motion time 0 at the first tick
    for m in ros.motion[::7]:
        assert m.joint_names == ['base'] and m.header.frame_id == 'stewart_home'
        assert len(m.points) == 26
        assert [stamp_ns(p.time_from_start) for p in m.points] == [k * STEP_NS for k in range(26)]
        t = (stamp_ns(m.header.stamp) - t0) / NS + np.arange(26) * 0.01
        s = motion.sample(t)
        poses = np.array([point_pose(p) for p in m.points]).T
        np.testing.assert_allclose(poses, s.value, atol=1e-12)
        np.testing.assert_allclose(np.array([point_rate(p) for p in m.points]).T, s.rate, atol=1e-12)
        np.testing.assert_allclose(np.array([point_accel(p) for p in m.points]).T, s.accel, atol=1e-12)
    # the look-ahead of one message is what later messages publish for the same instants
    for j in (0, 10, 30):
        for k in (1, 5, 25):
            np.testing.assert_array_equal(point_pose(ros.motion[j].points[k]),
                                          point_pose(ros.motion[j + k].points[0]))
    # leg lengths are the inverse kinematics of point 0, leg rates its time derivative
    for m, legs in zip(ros.motion[::9], ros.legs[::9]):
        assert list(legs.name) == [f'leg_{i}' for i in range(1, 7)]
        pose, rate = point_pose(m.points[0]), point_rate(m.points[0])
        np.testing.assert_allclose(legs.position, platform.leg_lengths(pose), atol=1e-12)
        np.testing.assert_allclose(legs.velocity, platform.leg_rates(pose, rate), atol=1e-12)
    q = ros.motion[40].points[0].transforms[0].rotation
    v = point_pose(ros.motion[40].points[0])
    np.testing.assert_allclose([q.x, q.y, q.z, q.w], quaternion_from_euler(v[3], v[4], v[5]), atol=1e-15)


def test_rate_over_sim_time_and_diagnostics(ros):
    node = ros.start_node(**TONE)
    ros.run(100 * NS, 301)                          # 3 s of sim time, /clock every 10 ms
    assert 290 <= len(ros.motion) <= 301
    assert 2 <= len(ros.diagnostics) <= 4           # about 1 Hz of sim time
    status = ros.diagnostics[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK
    assert values['state'] == 'running' and values['running'] == 'true'
    assert 90.0 <= float(values['rate_hz']) <= 110.0
    assert values['faults'] == '0' and values['skipped_grid_steps'] == '0'
    assert 0.0 < float(values['peak_leg_use_pct']) <= float(values['checked_peak_leg_use_pct']) + 1e-9
    # a clock jump of 50 ms gives one message (stamped at the new time) and counts the skipped steps
    ros.advance_to(103 * NS + 40 * 1_000_000)
    assert stamp_ns(ros.motion[-1].header.stamp) == 103 * NS + 40_000_000
    assert node._skipped == 3


def test_lower_rate_with_sim_time(ros):
    ros.start_node(rate_hz=25.0, **TONE)
    ros.run(10 * NS, 200)                           # 2 s of sim time
    assert 45 <= len(ros.motion) <= 51
    stamps = np.array([stamp_ns(m.header.stamp) for m in ros.motion])
    assert np.all(stamps % STEP_NS == 0) and np.all(np.diff(stamps) == 4 * STEP_NS)


def test_nothing_is_published_before_the_first_clock(ros):
    ros.start_node(**TONE)
    for _ in range(20):
        ros.executor.spin_once(timeout_sec=0.005)
    assert ros.motion == []


def test_start_and_stop_services(ros):
    node = ros.start_node(autostart=False, **{**TONE, 'ramp_in_s': 0.0})
    ros.run(NS, 10)
    assert len(ros.motion) == 10
    assert all(not np.any(point_pose(p)) for m in ros.motion for p in m.points)    # home
    idle_stop = ros.call('/disturbance/stop')
    assert idle_stop.success and 'already idle' in idle_stop.message
    reply = ros.call('/disturbance/start')
    assert reply.success, reply.message
    assert not ros.call('/disturbance/start').success                             # already starting
    ros.run(NS + 10 * STEP_NS, 50)
    t0 = stamp_ns(ros.motion[10].header.stamp)
    assert t0 == NS + 10 * STEP_NS
    motion = expected_motion(ramp_in_s=0.0)
    for m in ros.motion[10:60:10]:
        t = (stamp_ns(m.header.stamp) - t0) / NS
        np.testing.assert_allclose(point_pose(m.points[0]), motion.sample(t).value, atol=1e-12)
    again = ros.call('/disturbance/start')
    assert not again.success and 'already running' in again.message
    stop = ros.call('/disturbance/stop')
    assert stop.success and 'stopping' in stop.message
    n_before = len(ros.motion)
    ros.run(NS + 60 * STEP_NS, 60)                                                # 0.6 s > ramp_out_s
    after = ros.motion[n_before:]
    yaw = np.array([point_pose(m.points[0])[YAW] for m in after])
    assert np.all(yaw[-5:] == 0.0)                                                  # home
    assert np.max(np.abs(np.diff(yaw))) < 0.003                                     # no jump on the way
    assert node._state.value == 'idle'
    assert ros.call('/disturbance/stop').success                                  # idempotent
    assert ros.call('/disturbance/start').success                                 # can run again


@pytest.mark.parametrize(('changes', 'reason'), [
    ({'yaw.amplitudes_deg': [30.0]}, 'outside the workspace: leg_'),
    ({'yaw.amplitudes_deg': [2.0, 2.0]}, '2 amplitudes_deg but 1 frequencies_hz'),
    ({'pitch.phases_deg': [0.0]}, '1 phases_deg for 2 tones'),
    ({'waveform': 'square'}, "'square' is not one of"),
    ({'tones.axes': ['yaw', 'heave']}, "unknown axis 'heave'"),
    ({'rate_hz': 0.5}, ''),                                             # outside its declared range
    ({'rate_hz': 200.0}, 'must not exceed 1/lookahead_step_s'),         # sim-time grid
    ({'lookahead_s': 5.0, 'lookahead_step_s': 0.001}, 'more than 500'),
    ({'stewart.leg_max_m': 0.5}, ''),                                   # read-only
    ({'waveform': 'replay'}, 'replay.file: empty'),
    ({'waveform': 'chirp', 'chirp.amplitude_deg': 40.0}, 'outside the workspace'),
])
def test_invalid_parameter_sets_are_refused_with_the_reason(ros, changes, reason):
    node = ros.start_node(**TONE)
    before = node._motion
    results = node.set_parameters_atomically([Parameter(k, value=v) for k, v in changes.items()])
    assert not results.successful
    assert reason in results.reason and results.reason
    assert node._motion is before
    assert node.get_parameter('rate_hz').value == 100.0


def test_parameter_service_refuses_and_accepts(ros):
    node = ros.start_node(**TONE)
    client = AsyncParameterClient(ros.probe, 'disturbance')
    ros.spin_until(lambda: client.services_are_ready(), 'parameter services')
    future = client.set_parameters([Parameter('yaw.amplitudes_deg', value=[30.0])])
    ros.executor.spin_until_future_complete(future, timeout_sec=WALL_TIMEOUT_S)
    result = future.result().results[0]
    assert not result.successful and 'leg_' in result.reason
    future = client.set_parameters([Parameter('yaw.amplitudes_deg', value=[1.0])])
    ros.executor.spin_until_future_complete(future, timeout_sec=WALL_TIMEOUT_S)
    assert future.result().results[0].successful
    assert list(node.get_parameter('yaw.amplitudes_deg').value) == [1.0]


def test_accepted_waveform_takes_effect_at_the_next_start(ros):
    node = ros.start_node(**{**TONE, 'ramp_in_s': 0.0, 'ramp_out_s': 0.0})
    ros.run(NS, 5)
    assert node.set_parameters([Parameter('yaw.amplitudes_deg', value=[1.0])])[0].successful
    running = node._active
    ros.run(NS + 5 * STEP_NS, 5)
    assert node._active is running                                  # no jump while running
    assert ros.call('/disturbance/stop').success
    ros.run(NS + 10 * STEP_NS, 3)
    assert ros.call('/disturbance/start').success
    ros.run(NS + 13 * STEP_NS, 30)
    m = ros.motion[-1]
    t = (stamp_ns(m.header.stamp) - stamp_ns(ros.motion[-30].header.stamp)) / NS
    expected = expected_motion(ramp_in_s=0.0, ramp_out_s=0.0, yaw__amplitudes_deg=[1.0]).sample(t).value
    np.testing.assert_allclose(point_pose(m.points[0]), expected, atol=1e-12)


@pytest.mark.parametrize(('overrides', 'reason'), [
    ({'yaw__amplitudes_deg': [30.0], 'yaw__frequencies_hz': [0.3]}, 'outside the workspace: leg_'),
    ({'yaw__amplitudes_deg': [2.0], 'yaw__frequencies_hz': [0.3, 0.5]},
     '1 amplitudes_deg but 2 frequencies_hz'),
    ({'rate_hz': 50}, "expecting type 'DOUBLE'"),                      # an integer for a double
    ({'stewart__leg_max_m': 0.39}, 'home leg length'),
    ({'rate_hz': 5000.0}, 'invalid parameter'),
])
def test_invalid_configuration_at_start_raises(ros, overrides, reason):
    with pytest.raises(ConfigError, match=reason):
        ros.start_node(**overrides)


def test_main_exits_nonzero_without_traceback_on_an_invalid_configuration():
    assert main(['disturbance', '--ros-args', '-p', 'yaw.amplitudes_deg:=[30.0]',
                 '-p', 'yaw.frequencies_hz:=[0.3]']) == 1
    proc = subprocess.run(
        [sys.executable, '-m', 'stewart_disturbance.disturbance_node', '--ros-args',
         '-p', 'pitch.amplitudes_deg:=[45.0]', '-p', 'pitch.frequencies_hz:=[0.5]'],
        capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'outside the workspace' in proc.stderr + proc.stdout
    assert 'Traceback' not in proc.stderr


def test_run_time_workspace_fault_holds_the_pose_and_reports_error(ros):
    # a chirp checked over 1 s only: its rising frequency passes the leg speed limit near t = 1.9 s
    node = ros.start_node(waveform='chirp', chirp__axes=['yaw'], chirp__amplitude_deg=2.0,
                          chirp__f0_hz=0.1, chirp__f1_hz=10.0, chirp__duration_s=4.0,
                          ramp_in_s=0.0, ramp_out_s=0.5, check_horizon_s=1.0)
    t = 50 * NS
    k = 0
    while node._state.value != 'faulted':
        ros.advance_to(t + k * STEP_NS)
        k += 1
        assert k < 300, 'no fault'
    fault_at = len(ros.motion) - 1
    assert 1.3 < (stamp_ns(ros.motion[fault_at].header.stamp) - t) / NS < 2.0
    ros.run(t + k * STEP_NS, 120)                                    # > 1 s: diagnostics published
    held = point_pose(ros.motion[fault_at].points[0])
    assert abs(held[YAW]) > 0.0
    for m in ros.motion[fault_at:]:
        for p in m.points[::5]:
            np.testing.assert_array_equal(point_pose(p), held)
            assert not np.any(point_rate(p)) and not np.any(point_accel(p))
    np.testing.assert_array_equal(ros.legs[-1].position, ros.legs[fault_at].position)
    status = ros.diagnostics[-1].status[0]
    assert status.level == DiagnosticStatus.ERROR
    assert 'speed' in status.message and 'leg_' in status.message
    assert {kv.key: kv.value for kv in status.values}['faults'] == '1'
    refused = ros.call('/disturbance/start')
    assert not refused.success and 'faulted' in refused.message
    assert ros.call('/disturbance/stop').success                    # release: ramp home over ramp_out_s
    n = len(ros.motion)
    ros.run(t + (k + 120) * STEP_NS, 60)
    yaw = np.array([point_pose(m.points[0])[YAW] for m in ros.motion[n:]])
    assert yaw[-1] == 0.0 and np.max(np.abs(np.diff(yaw))) < abs(held[YAW]) / 10
    assert node._state.value == 'idle'


def test_wall_clock_messages_arrive(ros):
    node = ros.start_node(sim_time=False, **TONE)
    ros.spin_until(lambda: len(ros.motion) >= 5, 'five messages')
    stamps = [stamp_ns(m.header.stamp) for m in ros.motion]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    assert abs(node.get_clock().now().nanoseconds - stamps[-1]) < 5 * NS
    assert [stamp_ns(p.time_from_start) for p in ros.motion[-1].points][:3] == [0, STEP_NS, 2 * STEP_NS]
