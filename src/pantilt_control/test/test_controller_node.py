"""The controller node in one process: interfaces, safety, switching, parameters, lock-step ack.

Time is simulated (use_sim_time and a /clock publisher of the test), so staleness is exact; the executor is
spun until the awaited message has arrived, never for a fixed time.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3Stamped
from pantilt_runtime.executor import LowLatencyExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, Header
from std_srvs.srv import SetBool

from pantilt_control.controller_node import ControllerConfigError, ControllerNode, main
from pantilt_control.fxlms import FeedbackAvc
from pantilt_control.sysid import ArxModel, save_secondary_path

QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def _stamp(t: float) -> Time:
    sec = math.floor(t)
    return Time(sec=sec, nanosec=round((t - sec) * 1e9))


@pytest.fixture
def model_file(tmp_path):
    model = ArxModel(10.0, a=(-0.3,), b=(0.5, 0.2), delay=2, fit_percent=99.0)
    return str(save_secondary_path(tmp_path / 'path.yaml', [model, model]))


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


class Rig:
    """The rest of the graph: clock, hardware and tracker publishers, command and ack subscribers."""

    def __init__(self, context, node: ControllerNode) -> None:
        self.ctx = context
        self.node = node
        self.peer = rclpy.create_node('test_rig', context=context)
        self.executor = LowLatencyExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        p = self.peer
        self.clock = p.create_publisher(Clock, '/clock', QOS)
        self.js = p.create_publisher(JointState, '/pantilt/joint_states', QOS)
        self.angles = p.create_publisher(Vector3Stamped, '/vision/target_angles', QOS)
        self.found = p.create_publisher(Bool, '/vision/target_found', QOS)
        self.efforts: list[np.ndarray] = []
        self.acks: list[tuple[str, float]] = []
        self.u: list[np.ndarray] = []
        p.create_subscription(Float64MultiArray, '/pantilt/effort_command',
                              lambda m: self.efforts.append(np.array(m.data)), QOS)
        p.create_subscription(Header, '/control/processed',
                              lambda m: self.acks.append((m.frame_id, m.stamp.sec + m.stamp.nanosec * 1e-9)),
                              QOS)
        p.create_subscription(Float64MultiArray, '/control/u', lambda m: self.u.append(np.array(m.data)), QOS)
        self.enable = p.create_client(SetBool, '/controller/enable')
        self.wait(lambda: all(pub.get_subscription_count() >= 1 for pub in (self.js, self.angles, self.found))
                  and node._pub_effort.get_subscription_count() >= 1
                  and node._pub_processed.get_subscription_count() >= 1, 'discovery')

    def wait(self, condition, what: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.05)

    def set_time(self, t: float) -> None:
        self.clock.publish(Clock(clock=_stamp(t)))
        target = round(t * 1e9)
        self.wait(lambda: self.node.get_clock().now().nanoseconds == target, f'clock {t}')

    def joint_state(self, t: float, q=(0.0, 0.0), qd=(0.0, 0.0)) -> np.ndarray:
        msg = JointState(name=['pan', 'tilt'], position=[float(v) for v in q],
                         velocity=[float(v) for v in qd])
        msg.header.stamp = _stamp(t)
        n = len(self.acks)
        self.js.publish(msg)
        self.wait(lambda: len(self.acks) > n, f'ack of joint state {t}')
        assert self.acks[-1] == ('joint_states', pytest.approx(t))
        return self.efforts[-1]

    def frame(self, t: float, x: float, y: float, found: bool = True) -> np.ndarray:
        self.found.publish(Bool(data=found))
        self.wait(lambda: self.node._found_flag is found, 'target_found')
        msg = Vector3Stamped()
        msg.header.stamp = _stamp(t)
        msg.vector.x, msg.vector.y = x, y
        n = len(self.acks)
        self.angles.publish(msg)
        self.wait(lambda: len(self.acks) > n, f'ack of frame {t}')
        assert self.acks[-1] == ('image', pytest.approx(t))
        return self.efforts[-1]

    def step(self, t: float, q=(0.0, 0.0), error=(0.01, 0.01), found: bool = True) -> np.ndarray:
        """One 10 Hz frame: clock, ten joint states (100 Hz), then the frame captured at t."""
        for i in range(10):
            ti = t - 0.1 + 0.01 * (i + 1)
            self.set_time(ti)
            self.joint_state(ti, q)
        # image angles: x̃ = image_sign·angle with image_sign [1, −1]
        x, y = (error[0], -error[1]) if found else (math.nan, math.nan)
        return self.frame(t, x, y, found)

    def set(self, **params) -> list:
        return self.node.set_parameters([Parameter(k, value=v) for k, v in params.items()])

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.remove_node(self.peer)
        self.peer.destroy_node()
        self.node.destroy_node()
        self.executor.shutdown()


@pytest.fixture
def make_rig(context, model_file):
    rigs = []

    def make(**params) -> Rig:
        overrides = {'use_sim_time': True, 'model_file': model_file, 'input_timeout_s': 0.5, **params}
        node = ControllerNode(context=context,
                              parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        rig = Rig(context, node)
        rigs.append(rig)
        rig.set_time(0.0)
        return rig

    yield make
    for rig in rigs:
        rig.close()


def test_lock_step_ack_follows_the_command(make_rig) -> None:
    rig = make_rig(controller='asc')
    order: list[str] = []
    effort_publish = rig.node._pub_effort.publish
    ack_publish = rig.node._pub_processed.publish
    rig.node._pub_effort.publish = lambda m: (order.append('effort'), effort_publish(m))
    def ack(data: bytes) -> None:         # the node publishes the ack as serialised bytes
        order.append(f'ack:{deserialize_message(data, Header).frame_id}')
        ack_publish(data)

    rig.node._pub_processed.publish = ack
    rig.step(0.1)
    assert order[-2:] == ['effort', 'ack:image']
    assert order[:2] == ['effort', 'ack:joint_states']
    assert order.count('effort') == order.count('ack:image') + order.count('ack:joint_states') == 11


def test_trace_marks_a_frames_angles_and_its_command_when_tracing_is_on(make_rig, monkeypatch,
                                                                         tmp_path) -> None:
    from pantilt_runtime import trace

    monkeypatch.setenv(trace.ENV, str(tmp_path))
    rig = make_rig(controller='asc')
    before = time.monotonic_ns()
    rig.step(0.1)
    rig.node._trace.close()
    marks = trace.read_traces(tmp_path)
    key = 100_000_000                                # the frame's stamp, 0.1 s
    assert set(marks) == {'angles_received', 'command_published'}   # joint-state commands are not marked
    assert before < marks['angles_received'][key] <= marks['command_published'][key] < time.monotonic_ns()


def test_asc_runs_on_vision_and_holds_its_torque_on_joint_states(make_rig) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 6):
        torque = rig.step(0.1 * k, error=(0.01, 0.01))
    assert np.all(np.isfinite(torque)) and np.any(torque != 0.0)
    rig.set_time(0.51)
    np.testing.assert_allclose(rig.joint_state(0.51), torque)   # the held u feeds the watchdog
    assert rig.node.state == 'running'


def test_enable_service_turns_control_off_and_on(make_rig) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 4):
        assert np.any(rig.step(0.1 * k) != 0.0)
    assert rig.enable.wait_for_service(timeout_sec=5.0)
    future = rig.enable.call_async(SetBool.Request(data=False))
    rig.wait(future.done, 'enable service')
    assert future.result().success
    assert rig.node.get_parameter('enabled').value is False
    for k in range(4, 7):
        np.testing.assert_array_equal(rig.step(0.1 * k), 0.0)
    assert rig.node.state == 'disabled'
    future = rig.enable.call_async(SetBool.Request(data=True))
    rig.wait(future.done, 'enable service')
    assert future.result().success
    rig.step(0.7)
    assert np.any(rig.step(0.8) != 0.0)
    assert rig.node.state == 'running'


def test_switching_is_bumpless_and_resets_the_law(make_rig) -> None:
    rig = make_rig(controller='avc')
    q = (0.01, -0.02)
    for k in range(1, 30):
        rig.step(0.1 * k, q=q, error=(0.01 * math.sin(k), 0.005))
    old = rig.node.law
    assert isinstance(old, FeedbackAvc)
    assert rig.set(controller='asc')[0].successful
    assert rig.node.law is not old
    assert rig.node.law.samples == 0                       # a fresh (reset) ASC
    rig.set_time(3.01)
    np.testing.assert_array_equal(rig.joint_state(3.01, q), 0.0)   # ASC: the reset torque is zero
    assert rig.set(controller='avc')[0].successful
    law = rig.node.law
    assert isinstance(law, FeedbackAvc) and not np.any(law.weights)
    rig.set_time(3.02)
    # The AVC starts holding the joint angle it finds: no torque step. (A reference reset to zero would
    # command K_p·q/m ≈ 1.9e-3 N·m on pan here.)
    torque = rig.joint_state(3.02, q)
    np.testing.assert_allclose(torque, 0.0, atol=1e-12)
    assert rig.node.counts['switches'] == 2


def test_target_loss_gives_safe_output_and_relock(make_rig) -> None:
    rig = make_rig(controller='avc', **{'avc.taps': 16})   # short histories: re-lock within the test
    q = (0.01, -0.02)
    for k in range(1, 40):
        rig.step(0.1 * k, q=q, error=(0.02 * math.sin(0.3 * k), 0.0))
    w = rig.node.law.weights.copy()
    for k in range(40, 45):
        torque = rig.step(0.1 * k, q=q, found=False)
        assert rig.node.state == 'target_lost'
        np.testing.assert_allclose(rig.node.law.estimates['u'], q)   # the inner loop holds the joint angle …
        np.testing.assert_allclose(torque, 0.0, atol=1e-12)  # … where it is: no torque
    np.testing.assert_array_equal(rig.node.law.weights, w)  # adaptation frozen
    for k in range(45, 75):                   # the histories refill (taps + model length), then it adapts
        rig.step(0.1 * k, q=q, error=(0.02 * math.sin(0.3 * k), 0.0))
    assert rig.node.state == 'running'
    assert not np.array_equal(rig.node.law.weights, w)      # re-locked: adapting again
    assert rig.node.counts['lost_frames'] == 5


def test_target_loss_with_asc_holds_the_joints_where_the_target_was_centred(make_rig) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 5):
        rig.step(0.1 * k)                      # x̃ = 0.01 rad on both axes at q = 0: centred at q = −0.01
    np.testing.assert_array_equal(rig.step(0.5, found=False), 0.0)   # no joint state in the hold yet
    assert rig.node.state == 'target_lost'
    rig.set_time(0.51)
    away = rig.joint_state(0.51, (0.0, 0.0))
    assert np.all(away < 0.0)                  # pulled towards −0.01 rad
    rig.set_time(0.52)
    there = rig.joint_state(0.52, (-0.01, -0.01))
    # at the hold angle, at rest: the D/A code nearest zero (the modulator's error feedback may pay back one)
    np.testing.assert_allclose(there, 0.0, atol=np.max(np.abs(away)) * 0.05)


def test_target_loss_with_asc_and_lost_hold_off_gives_zero_torque(make_rig) -> None:
    rig = make_rig(controller='asc', **{'asc.lost_hold_hz': 0.0})
    for k in range(1, 5):
        rig.step(0.1 * k)
    np.testing.assert_array_equal(rig.step(0.5, found=False), 0.0)
    rig.set_time(0.51)
    np.testing.assert_array_equal(rig.joint_state(0.51), 0.0)
    assert rig.node.state == 'target_lost'


def test_found_flag_false_counts_as_lost_even_with_angles(make_rig) -> None:
    rig = make_rig(controller='asc')
    rig.step(0.1)
    rig.set_time(0.2)
    rig.joint_state(0.2)
    np.testing.assert_array_equal(rig.frame(0.2, 0.01, 0.01, found=False), 0.0)
    assert rig.node.state == 'target_lost'


def test_stale_vision_freezes_and_holds_then_relocks(make_rig) -> None:
    rig = make_rig(controller='avc', input_timeout_s=0.3)
    q = (0.01, 0.0)
    for k in range(1, 20):
        rig.step(0.1 * k, q=q, error=(0.01 * math.sin(k), 0.0))
    w = rig.node.law.weights.copy()
    for i in range(1, 60):                      # 0.6 s of joint states and no vision
        rig.set_time(1.9 + 0.01 * i)
        torque = rig.joint_state(1.9 + 0.01 * i, q)
    assert rig.node.state == 'vision_stale'
    np.testing.assert_allclose(torque, 0.0, atol=1e-12)    # holding the current joint angle
    np.testing.assert_array_equal(rig.node.law.weights, w)
    assert rig.node.counts['stale_vision'] == 1
    rig.step(2.6, q=q)
    assert rig.node.state == 'running'


def test_stale_joint_states_give_zero_torque(make_rig) -> None:
    rig = make_rig(controller='asc', input_timeout_s=0.3)
    for k in range(1, 5):
        rig.step(0.1 * k)
    rig.set_time(1.0)                           # 0.6 s without joint states
    np.testing.assert_array_equal(rig.frame(1.0, 0.01, 0.01), 0.0)
    assert rig.node.state == 'joint_states_stale'


@pytest.mark.parametrize(('x', 'y'), [(math.nan, 0.01), (math.inf, 0.0), (0.0, -math.inf)])
def test_malformed_angles_are_dropped_and_counted(make_rig, x: float, y: float) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 4):
        rig.step(0.1 * k)
    samples = rig.node.law.samples
    rig.frame(0.4, x, y)                        # acknowledged (lock-step goes on), not used
    assert rig.node.law.samples == samples
    assert rig.node.counts['dropped_angles'] == 1


@pytest.mark.parametrize('topic, counter', [('angles', 'dropped_angles'), ('js', 'dropped_joint_states'),
                                             ('found', 'dropped_found')])
def test_bytes_that_are_no_message_are_dropped_and_counted(make_rig, topic: str, counter: str) -> None:
    rig = make_rig(controller='asc')
    rig.step(0.1)
    samples, found = rig.node.law.samples, rig.node._found_flag
    n_acks = len(rig.acks)
    getattr(rig, topic).publish(b'\x00\x01\x00\x00')   # CDR header only: every field missing
    rig.wait(lambda: rig.node.counts[counter] == 1, counter)
    assert len(rig.acks) == n_acks                        # no stamp to acknowledge
    assert rig.node.law.samples == samples and rig.node._found_flag is found
    rig.step(0.2)                                         # and the loop goes on
    assert rig.node.law.samples == samples + 1


def test_non_finite_joint_states_are_dropped_and_counted(make_rig) -> None:
    rig = make_rig(controller='avc')
    rig.step(0.1)
    rig.set_time(0.11)
    before = len(rig.node._buffer)
    rig.joint_state(0.11, q=(math.nan, 0.0))
    rig.joint_state(0.11, q=(0.0, 0.0), qd=(math.inf, 0.0))
    assert rig.node.counts['dropped_joint_states'] == 2
    assert len(rig.node._buffer) == before
    status = _diagnostic(rig)
    assert status['dropped_joint_states'] == '2'
    assert status['controller'] == 'avc'


def test_diagnostics_report_state_rates_and_compute_time(make_rig) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 6):
        rig.step(0.1 * k)
    status = _diagnostic(rig)
    for key in ('state', 'vision_rate_hz', 'joint_state_rate_hz', 'compute_time_mean_ms',
                'compute_time_max_ms',
                'saturation_count', 'dropped_angles', 'lost_frames'):
        assert key in status
    assert status['state'] == 'running'
    assert float(status['compute_time_max_ms']) > 0.0


@pytest.mark.parametrize(('params', 'reason'), [
    ({'asc.phi': 0.0}, 'phi'),
    ({'asc.m_lower': [5000.0, 20000.0]}, 'm_lower'),
    ({'avc.algorithm': 'rls'}, 'algorithm'),
    ({'inner.kp': 0.0}, 'kp'),
    ({'controller': 'pid'}, 'controller'),
    ({'image_sign': [1.0, 0.5]}, 'image_sign'),
    ({'controller': 'avc', 'model_file': '/nonexistent/model.yaml'}, 'does not exist'),
    ({'controller': 'avc', 'frame_rate_hz': 30.0}, 'identified at 10 Hz but the frame rate is 30 Hz'),
])
def test_parameters_refused_at_set_time_with_the_reason(make_rig, params: dict, reason: str) -> None:
    rig = make_rig(controller='asc')
    law = rig.node.law
    result = rig.node.set_parameters_atomically([Parameter(k, value=v) for k, v in params.items()])
    assert not result.successful
    assert reason in result.reason
    assert rig.node.law is law


def test_parameter_change_rebuilds_the_law(make_rig) -> None:
    rig = make_rig(controller='avc')
    assert rig.set(**{'avc.taps': 8})[0].successful
    assert rig.node.law.params.taps == 8


@pytest.mark.parametrize(('params', 'reason'), [
    ({'controller': 'avc', 'model_file': '/nonexistent/model.yaml'}, 'does not exist'),
    ({'controller': 'avc', 'frame_rate_hz': 100.0}, 'frame rate is 100 Hz'),
    ({'asc.eta': 0.0}, 'eta'),
    ({'preset': 'fastest'}, 'preset'),
])
def test_parameters_refused_at_start_with_the_reason(context, model_file, params: dict, reason: str) -> None:
    overrides = {'model_file': model_file, **params}
    with pytest.raises(ControllerConfigError, match=reason):
        ControllerNode(context=context,
                       parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_main_exits_non_zero_on_invalid_parameters(capfd) -> None:
    assert main(['--ros-args', '-p', 'asc.phi:=0.0']) == 1     # the console script exits with it
    assert 'phi' in capfd.readouterr().err


def test_bare_off_on_the_command_line_is_the_off_controller() -> None:
    # `-p controller:=off` is YAML: the value arrives as the boolean false.
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['--ros-args', '-p', 'controller:=off'])
    node = None
    try:
        node = ControllerNode(context=ctx)
        assert node.get_parameter('controller').value is False
        assert node.law is None
        assert node.diagnostics().values[0].value == 'off'
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize('value', [True, 1, 0.0, ['asc']])
def test_controller_of_another_type_is_refused_at_start(context, model_file, value) -> None:
    with pytest.raises(ControllerConfigError, match='controller: one of'):
        ControllerNode(context=context, parameter_overrides=[
            Parameter('model_file', value=model_file), Parameter('controller', value=value)])


def test_controller_set_to_false_switches_off_and_true_is_refused(make_rig) -> None:
    rig = make_rig(controller='asc')
    assert rig.node.law is not None
    refused = rig.set(controller=True)[0]
    assert not refused.successful
    assert 'controller: one of' in refused.reason
    assert rig.node.law is not None
    assert rig.set(controller=False)[0].successful
    assert rig.node.law is None
    assert np.array_equal(rig.step(0.1), np.zeros(2))
    assert rig.set(controller='asc')[0].successful
    assert rig.node.law is not None


def test_a_frames_found_flag_counts_even_when_its_angles_arrive_in_the_same_wait(make_rig) -> None:
    # a tracker that keeps finite angles while it says "lost": the flag, published first, must win
    rig = make_rig(controller='asc')
    rig.step(0.1)
    rig.step(0.2)
    lost = rig.node.counts['lost_frames']
    msg = Vector3Stamped()
    msg.header.stamp = _stamp(0.3)
    msg.vector.x, msg.vector.y = 0.01, -0.01
    n = len(rig.acks)
    rig.found.publish(Bool(data=False))       # both queued before the executor looks
    rig.angles.publish(msg)
    rig.wait(lambda: len(rig.acks) > n, 'ack of frame 0.3')
    assert rig.node.counts['lost_frames'] == lost + 1


def _diagnostic(rig: Rig) -> dict[str, str]:
    return {kv.key: kv.value for kv in rig.node.diagnostics().values}


def _adapt_and_stop(make_rig, path, frames: int = 20) -> int:
    """An ASC node with ``state_file`` fed ``frames`` frames (to 0.1·frames s), then destroyed (it saves)."""
    rig = make_rig(controller='asc', state_file=str(path))
    for k in range(1, frames + 1):
        rig.step(0.1 * k, error=(0.01 * math.sin(k), 0.005))
    samples = rig.node.law.samples
    rig.close()
    return samples


def test_a_restarted_asc_goes_on_from_its_saved_state(make_rig, tmp_path) -> None:
    path = tmp_path / 'asc.state'
    samples = _adapt_and_stop(make_rig, path)
    assert path.is_file()
    rig = make_rig(controller='asc', state_file=str(path))
    assert _diagnostic(rig)['warm_start'].startswith('pending')
    rig.step(2.5)
    assert rig.node.law.samples == samples + 1          # the saved law, not a reset one
    assert _diagnostic(rig)['warm_start'] == 'yes: went on from the state of 0.5 s before'


@pytest.mark.parametrize(('params', 'first', 'reason'), [
    ({'asc.eta': 2.5}, 2.5, 'saved with other parameters'),
    ({}, 35.0, '33.0 s old (state_max_age_s 30)'),
    ({'state_max_age_s': 0.2}, 2.5, '0.5 s old (state_max_age_s 0.2)'),
    ({}, 1.5, 'time went back'),
])
def test_a_saved_state_of_other_parameters_or_age_is_not_used(make_rig, tmp_path, params, first,
                                                             reason) -> None:
    path = tmp_path / 'asc.state'
    _adapt_and_stop(make_rig, path)
    rig = make_rig(controller='asc', state_file=str(path), **params)
    rig.step(first)
    assert rig.node.law.samples == 1                     # started from its reset state
    assert reason in _diagnostic(rig)['warm_start']


def test_state_saved_periodically_and_not_for_the_avc(make_rig, tmp_path) -> None:
    path = tmp_path / 'asc.state'
    rig = make_rig(controller='asc', state_file=str(path), state_save_period_s=0.1)
    rig.step(0.1)
    rig.set_time(0.35)                                   # the save timer runs on the node's (sim) clock
    rig.wait(lambda: path.is_file(), 'a periodic save')
    assert int(_diagnostic(rig)['state_saves']) >= 1
    avc_path = tmp_path / 'avc.state'
    avc = make_rig(controller='avc', state_file=str(avc_path), state_save_period_s=0.1)
    avc.step(0.1)
    avc.set_time(0.35)
    avc.close()
    assert not avc_path.exists()


def test_a_restarted_asc_started_disabled_goes_on_once_enabled(make_rig, tmp_path) -> None:
    """As the fault suite restarts it: disabled, then ~/enable, then the first frame."""
    path = tmp_path / 'asc.state'
    samples = _adapt_and_stop(make_rig, path)
    rig = make_rig(controller='asc', state_file=str(path), enabled=False)
    rig.step(2.2)
    assert rig.set(enabled=True)[0].successful
    rig.step(2.5)
    assert rig.node.law.samples == samples + 1
    assert _diagnostic(rig)['warm_start'].startswith('yes')


def test_a_law_rebuilt_before_the_first_sample_drops_the_saved_state(make_rig, tmp_path) -> None:
    path = tmp_path / 'asc.state'
    _adapt_and_stop(make_rig, path)
    rig = make_rig(controller='asc', state_file=str(path))
    assert rig.set(**{'asc.eta': 2.5})[0].successful
    rig.step(2.5)
    assert rig.node.law.samples == 1
    assert 'rebuilt with other parameters' in _diagnostic(rig)['warm_start']


def test_time_jumping_back_resets_the_node_and_counts_what_came_before_it_apart(make_rig) -> None:
    """A simulator restarted under the node: inputs of the new time that come before this node's clock
    jumps are refused as out of order (behind its stamps); after the jump nothing is, and the law restarts.
    """
    rig = make_rig(controller='asc')
    for k in range(10, 15):
        rig.step(0.1 * k)
    assert rig.node.law.samples == 5
    status = _diagnostic(rig)
    assert status['time_resets'] == '0' and status['out_of_order_since_time_reset'] == '0'
    # the new simulator's first frame and joint state (stamps near 0) reach the node before its /clock
    rig.joint_state(0.05)
    rig.frame(0.1, 0.01, -0.01)
    assert rig.node.counts['out_of_order_angles'] == 1
    assert rig.node.counts['out_of_order_joint_states'] == 1
    rig.set_time(0.1)                         # now its clock jumps back
    assert rig.node.counts['time_resets'] == 1
    assert rig.node.law.samples == 0          # restarted from its reset state
    for k in range(2, 6):
        rig.step(0.1 * k)
    status = _diagnostic(rig)
    assert status['time_resets'] == '1'
    assert status['out_of_order_angles'] == '1' and status['out_of_order_joint_states'] == '1'
    assert status['out_of_order_since_time_reset'] == '0'
    assert rig.node.state == 'running'
    # an input still behind after the reset counts there
    rig.frame(0.3, 0.01, -0.01)
    status = _diagnostic(rig)
    assert status['out_of_order_since_time_reset'] == '1'


def test_diagnostics_carry_the_asc_frequency_estimators_window_restarts_and_tones(make_rig) -> None:
    rig = make_rig(controller='asc')
    for k in range(1, 4):
        rig.step(0.1 * k)
    status = _diagnostic(rig)
    assert status['freq_changes'] == '0' and status['freq_gaps'] == '0'
    assert status['frequencies_hz'] == ''            # no tone placed yet
    rig.node.law._estimator.changes = 2               # as a change of the disturbance would count
    rig.node.law._adaptive.set_slot(0, 0.5)
    status = _diagnostic(rig)
    assert status['freq_changes'] == '2' and status['frequencies_hz'] == '0.500'
    avc = make_rig(controller='avc')
    status = _diagnostic(avc)
    assert 'freq_changes' not in status and status['frequencies_hz'] == ''
