"""The identify node in one process against the rig's plant (lock-step through its acks)."""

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
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header

from pantilt_control.identify_node import IdentifyConfigError, IdentifyNode
from pantilt_control.sysid import load_secondary_path
from pantilt_hw.plant import PanTiltPlant, RigParameters

QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def _stamp(t: float) -> Time:
    sec = math.floor(t)
    return Time(sec=sec, nanosec=round((t - sec) * 1e9))


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def run_identification(context, output: str, **params) -> IdentifyNode:
    node = IdentifyNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in {'output': output, 'duration_s': 40.0, **params}.items()])
    peer = rclpy.create_node('test_plant', context=context)
    executor = LowLatencyExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    efforts: list[np.ndarray] = []
    acks: list[str] = []
    peer.create_subscription(Float64MultiArray, '/pantilt/effort_command',
                             lambda m: efforts.append(np.array(m.data)), QOS)
    peer.create_subscription(Header, '/control/processed', lambda m: acks.append(m.frame_id), QOS)
    js = peer.create_publisher(JointState, '/pantilt/joint_states', QOS)
    angles = peer.create_publisher(Vector3Stamped, '/vision/target_angles', QOS)

    def wait(cond) -> None:
        deadline = time.monotonic() + 10.0
        while not cond():
            assert time.monotonic() < deadline
            executor.spin_once(timeout_sec=0.05)

    wait(lambda: js.get_subscription_count() and angles.get_subscription_count()
         and node._pub_processed.get_subscription_count() and node._pub_effort.get_subscription_count())
    plant = PanTiltPlant(RigParameters())
    rng = np.random.default_rng(0)

    def exchange(publisher, msg) -> None:
        n = len(acks)
        publisher.publish(msg)
        wait(lambda: len(acks) > n and len(efforts) >= len(acks))
        plant.set_torque_command(efforts[-1])

    pending: list[tuple[float, np.ndarray]] = []
    step = 0
    try:
        while not node.done:
            t = step * 0.01
            if step % 10 == 0:   # exposure: the camera sees q (no base motion) plus noise
                pending.append((t, plant.joint_angle + rng.normal(0.0, 6e-5, 2)))
            if pending and t >= pending[0][0] + 0.1 - 1e-9:   # delivery one frame later
                stamp, x = pending.pop(0)
                msg = Vector3Stamped()
                msg.header.stamp = _stamp(stamp)
                msg.vector.x, msg.vector.y = float(x[0]), float(-x[1])   # image_sign [1, −1]
                exchange(angles, msg)
            q, qd = plant.measure_joints()
            msg = JointState(name=['pan', 'tilt'], position=list(q), velocity=list(qd))
            msg.header.stamp = _stamp(t)
            exchange(js, msg)
            plant.advance(0.01)
            step += 1
    finally:
        executor.remove_node(node)
        executor.remove_node(peer)
        peer.destroy_node()
        node.destroy_node()
        executor.shutdown()
    return node


def test_live_identification_saves_a_model_with_the_delay(context, tmp_path) -> None:
    path = tmp_path / 'live.yaml'
    node = run_identification(context, str(path))
    assert node.exit_code == 0
    pan, tilt = load_secondary_path(path, sample_rate_hz=10.0)
    for model in (pan, tilt):
        assert model.delay == 2
        assert model.fit_percent > 90.0
        assert model.dc_gain == pytest.approx(1.0, abs=0.05)
    assert path.read_text().startswith('# Secondary path')


def test_live_identification_refuses_to_overwrite(context, tmp_path) -> None:
    path = tmp_path / 'exists.yaml'
    path.write_text('keep me\n')
    node = run_identification(context, str(path), duration_s=20.0)
    assert node.exit_code == 1
    assert path.read_text() == 'keep me\n'


def test_invalid_parameters_are_refused(context) -> None:
    with pytest.raises(IdentifyConfigError, match='criterion'):
        IdentifyNode(context=context, parameter_overrides=[Parameter('criterion', value='bic')])
    with pytest.raises(IdentifyConfigError, match='kp'):
        IdentifyNode(context=context, parameter_overrides=[Parameter('inner.kp', value=0.0)])
