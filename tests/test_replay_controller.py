"""Controller replay: a run's controller inputs, played into a fresh controller, reproduce its commands.

tests/data/controller_replay (made by tests/data/regenerate.py: 4 s of a lock-step simulated run, ASC,
base shaken 2 deg at 0.6 Hz on yaw and pitch) holds the controller's inputs (``/vision/target_angles``,
``/vision/target_found``, ``/pantilt/joint_states``), its outputs (``/pantilt/effort_command``) and its
lock-step acks (``/control/processed``: the stamp and kind of the input each command answers, published
right after the command). The replay feeds a fresh ``controller`` node, built with the run's parameters
(tests/data/controller.params.yaml), exactly the inputs the original processed, in the order it processed
them (the acks' order), with ``/clock`` at the recorded time of each; after each input it waits for the
command and the ack. Every command must equal the recorded one within numerical noise, so a change to a
control law (here: the ASC's eta 2.0 -> 2.2, or its boundary layer) makes the replay fail.
"""

from __future__ import annotations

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
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray, Header  # noqa: E402

from pantilt_tools.bags import read_raw  # noqa: E402

controller_node = pytest.importorskip('pantilt_control.controller_node')

DATA = Path(__file__).resolve().parent / 'data'
BAG = DATA / 'controller_replay'
PARAMS = DATA / 'controller.params.yaml'
DOMAIN = int(os.environ.get('ROS_DOMAIN_ID', '27'))
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
REL_TOL, ABS_TOL = 1e-9, 1e-15   # N·m: the same arithmetic on the same inputs


def stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class Recording:
    """The golden run: acks in order with their commands, and the raw inputs by stamp."""

    def __init__(self) -> None:
        self.acks: list[tuple[str, int, int]] = []        # (kind, input stamp, receive time) in order
        self.commands: list[list[float]] = []
        self.found: list[bytes] = []
        self.angles: dict[int, bytes] = {}
        self.angle_order: list[int] = []
        self.joints: dict[int, bytes] = {}
        classes = {'/vision/target_angles': Vector3Stamped, '/pantilt/joint_states': JointState}
        for topic, _, t_ns, data in read_raw(BAG):
            if topic == '/control/processed':
                ack = deserialize_message(data, Header)
                self.acks.append((ack.frame_id, stamp_ns(ack), t_ns))
            elif topic == '/pantilt/effort_command':
                self.commands.append(list(deserialize_message(data, Float64MultiArray).data))
            elif topic == '/vision/target_found':
                self.found.append(data)
            elif topic in classes:
                stamp = stamp_ns(deserialize_message(data, classes[topic]).header)
                if topic == '/vision/target_angles':
                    self.angles[stamp] = data
                    self.angle_order.append(stamp)
                else:
                    self.joints[stamp] = data


@pytest.fixture(scope='module')
def recording() -> Recording:
    rec = Recording()
    assert len(rec.commands) == len(rec.acks) > 100
    assert len(rec.found) == len(rec.angles)
    return rec


def replay(rec: Recording, overrides: dict[str, str] | None = None) -> list[list[float]]:
    """Commands of a fresh controller fed the recorded inputs in the recorded processing order."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    cli = ['--ros-args', '--params-file', str(PARAMS)]
    for name, value in (overrides or {}).items():
        cli += ['-p', f'{name}:={value}']
    controller = controller_node.ControllerNode(context=context, use_global_arguments=False, cli_args=cli)
    peer = Node('controller_replay_test', context=context)
    pubs = {
        'clock': peer.create_publisher(Clock, '/clock', RELIABLE),
        'found': peer.create_publisher(Bool, '/vision/target_found', RELIABLE),
        'image': peer.create_publisher(Vector3Stamped, '/vision/target_angles', RELIABLE),
        'joint_states': peer.create_publisher(JointState, '/pantilt/joint_states', RELIABLE),
    }
    commands: list[list[float]] = []
    acks: list[Header] = []
    peer.create_subscription(Float64MultiArray, '/pantilt/effort_command',
                             lambda m: commands.append(list(m.data)), RELIABLE)
    peer.create_subscription(Header, '/control/processed', acks.append, RELIABLE)
    executor = LowLatencyExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(peer)

    def spin_until(condition, timeout_s: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.01)
        return True

    try:
        assert spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                          and controller._pub_effort.get_subscription_count() > 0
                          and controller._pub_processed.get_subscription_count() > 0)
        image_index = {stamp: i for i, stamp in enumerate(rec.angle_order)}
        for k, (kind, stamp, t_ns) in enumerate(rec.acks):
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
            pubs['clock'].publish(clock)
            assert spin_until(lambda t_ns=t_ns: controller.get_clock().now().nanoseconds == t_ns)
            if kind == 'image':
                pubs['found'].publish(rec.found[image_index[stamp]])
                assert spin_until(lambda: controller._found_flag is not None)
                pubs['image'].publish(rec.angles[stamp])
            else:
                pubs['joint_states'].publish(rec.joints[stamp])
            assert spin_until(lambda k=k: len(acks) == k + 1 and len(commands) == k + 1), f'no answer to {k}'
            assert (acks[k].frame_id, stamp_ns(acks[k])) == (kind, stamp)
        return commands
    finally:
        for node in (controller, peer):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def test_recording_covers_the_run(recording: Recording) -> None:
    kinds = [kind for kind, _, _ in recording.acks]
    assert kinds.count('image') == 40
    assert kinds.count('joint_states') > 300
    assert all(stamp in recording.angles for kind, stamp, _ in recording.acks if kind == 'image')
    assert all(stamp in recording.joints for kind, stamp, _ in recording.acks if kind == 'joint_states')
    torques = np.array(recording.commands)
    assert np.count_nonzero(torques) > len(torques)   # the controller acted on both axes


def test_replay_reproduces_the_commands(recording: Recording) -> None:
    replayed = np.array(replay(recording))
    expected = np.array(recording.commands)
    np.testing.assert_allclose(replayed, expected, rtol=REL_TOL, atol=ABS_TOL)


@pytest.mark.parametrize('override', [{'asc.eta': '2.2'}, {'asc.phi': '1.1'}])
def test_a_changed_control_law_fails_the_replay(recording: Recording, override: dict[str, str]) -> None:
    replayed = np.array(replay(recording, override))
    expected = np.array(recording.commands)
    assert not np.allclose(replayed, expected, rtol=REL_TOL, atol=ABS_TOL)
    scale = np.max(np.abs(expected), axis=0)
    assert np.max(np.abs(replayed - expected) / scale) > 1e-3
