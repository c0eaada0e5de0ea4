"""pantilt_tools.bags: offline writer/reader, independent readers, errors, and record/play over DDS."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest
import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray, String

from pantilt_tools.bags import (
    RECORD_DEPTH,
    BagError,
    BagPlayer,
    BagRecorder,
    adapted_qos,
    bag_summary,
    read_bag,
    read_raw,
    record_depth,
    write_bag,
)
from pantilt_tools.bags.typestore import msg_field_type

DOMAIN = int(os.environ.get('ROS_DOMAIN_ID', '27'))
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def sample_messages() -> list[tuple[str, str, int, object]]:
    out = []
    for i in range(10):
        v = Vector3Stamped()
        v.header.stamp.sec, v.header.stamp.nanosec = 100 + i, 5000 * i
        v.header.frame_id = 'camera'
        v.vector.x, v.vector.y = 0.001 * i, -0.002 * i
        t_ns = 1_000_000_000 + i * 100_000_000
        out.append(('/vision/target_angles', 'geometry_msgs/msg/Vector3Stamped', t_ns, v))
        js = JointState(name=['pan', 'tilt'], position=[0.1 * i, -0.1 * i])
        out.append(('/pantilt/joint_states', 'sensor_msgs/msg/JointState', t_ns + 5, js))
    img = Image(height=2, width=3, encoding='mono8', step=3, data=bytes(range(6)))
    out.append(('/camera/image_raw', 'sensor_msgs/msg/Image', 2_000_000_000, img))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_write_then_read_round_trip(tmp_path: Path, storage: str) -> None:
    messages = sample_messages()
    counts = write_bag(tmp_path / 'bag', messages, storage=storage)
    assert counts == {'/vision/target_angles': 10, '/pantilt/joint_states': 10, '/camera/image_raw': 1}
    back = list(read_bag(tmp_path / 'bag'))
    assert [(t, ty, ns) for t, ty, ns, _ in back] == [(t, ty, ns) for t, ty, ns, _ in messages]
    for (_, _, _, a), (_, _, _, b) in zip(messages, back):
        assert a == b  # field-wise equality of rclpy messages
    summary = bag_summary(tmp_path / 'bag')
    assert summary.storage_id == storage
    assert summary.message_count == 21
    assert summary.start_ns == 1_000_000_000
    assert summary.duration_ns == 1_000_000_000
    assert {t.name: t.count for t in summary.topics} == counts


def test_independent_readers_agree(tmp_path: Path) -> None:
    """rosbags AnyReader and the mcap package read our MCAP bag: counts, types, stamps."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    messages = sample_messages()
    write_bag(tmp_path / 'bag', messages)
    expected = [(t, ty, ns) for t, ty, ns, _ in messages]

    with AnyReader([tmp_path / 'bag'], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        got = []
        for conn, ns, raw in reader.messages():
            got.append((conn.topic, conn.msgtype, ns))
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/vision/target_angles':
                index = (ns - 1_000_000_000) // 100_000_000
                assert msg.header.stamp.sec == 100 + index
                assert msg.vector.y == pytest.approx(-0.002 * index)
    assert got == expected

    files = list((tmp_path / 'bag').glob('*.mcap'))
    assert len(files) == 1
    with files[0].open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(messages)
        schemas = {s.id: s.name for s in summary.schemas.values()}
        channel_types = {c.topic: schemas[c.schema_id] for c in summary.channels.values()}
        assert channel_types == {t: ty for t, ty, _ in expected}
        assert all(c.message_encoding == 'cdr' for c in summary.channels.values())
        got = [(channel.topic, message.log_time) for _s, channel, message in reader.iter_messages()]
    assert got == [(t, ns) for t, _, ns in expected]


def test_metadata_is_rosbag2_version_9(tmp_path: Path) -> None:
    import yaml
    write_bag(tmp_path / 'bag', sample_messages())
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    for topic in meta['topics_with_message_count']:
        assert topic['topic_metadata']['offered_qos_profiles'] == []
        assert topic['topic_metadata']['type_description_hash'].startswith('RIHS01_')


@pytest.mark.parametrize(('case', 'match'), [
    ('exists', 'already exists'),
    ('storage', "unknown storage 'zip'"),
    ('two_types', 'two types'),
    ('wrong_class', 'not a'),
    ('unknown_type', 'nope_msgs'),
])
def test_write_refusals(tmp_path: Path, case: str, match: str) -> None:
    out = tmp_path / 'bag'
    s = String(data='x')
    if case == 'exists':
        out.mkdir()
        args = (out, [('/a', 'std_msgs/msg/String', 1, s)])
        kwargs = {}
    elif case == 'storage':
        args, kwargs = (out, []), {'storage': 'zip'}
    elif case == 'two_types':
        args = (out, [('/a', 'std_msgs/msg/String', 1, s),
                      ('/a', 'std_msgs/msg/Float64MultiArray', 2, Float64MultiArray())])
        kwargs = {}
    elif case == 'wrong_class':
        args, kwargs = (out, [('/a', 'std_msgs/msg/Float64MultiArray', 1, s)]), {}
    else:
        args, kwargs = (out, [('/a', 'nope_msgs/msg/Nothing', 1, s)]), {}
    with pytest.raises(BagError, match=match):
        write_bag(*args, **kwargs)


def _damage(bag: Path, how: str) -> None:
    data_file = next(bag.glob('*.mcap'))
    raw = bytearray(data_file.read_bytes())
    if how == 'truncated':
        data_file.write_bytes(raw[: len(raw) // 2])
    elif how == 'flipped':
        for i in range(100, len(raw) - 600, 5):
            raw[i] ^= 0x5A
        data_file.write_bytes(bytes(raw))
    elif how == 'metadata':
        (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n')
    elif how == 'no_metadata':
        (bag / 'metadata.yaml').unlink()
    elif how == 'no_data':
        data_file.unlink()


@pytest.mark.parametrize('how', ['truncated', 'flipped', 'metadata', 'no_metadata', 'no_data'])
def test_damaged_bags_raise_bag_error(tmp_path: Path, how: str) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, sample_messages())
    _damage(bag, how)
    with pytest.raises(BagError):
        list(read_bag(bag))


def test_missing_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match='does not exist'):
        list(read_raw(tmp_path / 'nothing'))
    with pytest.raises(BagError, match='does not exist'):
        bag_summary(tmp_path / 'nothing')


@pytest.mark.parametrize(('idl', 'spelled', 'refs'), [
    ('double', 'float64', []),
    ('float', 'float32', []),
    ('boolean', 'bool', []),
    ('octet', 'byte', []),
    ('sequence<uint8>', 'uint8[]', []),
    ('sequence<double, 3>', 'float64[<=3]', []),
    ('double[9]', 'float64[9]', []),
    ('string<=10', 'string<=10', []),
    ('std_msgs/Header', 'std_msgs/Header', ['std_msgs/msg/Header']),
    ('sequence<rcl_interfaces/FloatingPointRange, 1>', 'rcl_interfaces/FloatingPointRange[<=1]',
     ['rcl_interfaces/msg/FloatingPointRange']),
])
def test_msg_field_type(idl: str, spelled: str, refs: list[str]) -> None:
    assert msg_field_type(idl) == (spelled, refs)


@pytest.mark.parametrize(('rel', 'dur', 'expect_rel', 'expect_dur'), [
    ([], [], ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE),
    ([ReliabilityPolicy.RELIABLE], [DurabilityPolicy.TRANSIENT_LOCAL], ReliabilityPolicy.RELIABLE,
     DurabilityPolicy.TRANSIENT_LOCAL),
    ([ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT],
     [DurabilityPolicy.TRANSIENT_LOCAL, DurabilityPolicy.VOLATILE],
     ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
])
def test_adapted_qos(rel, dur, expect_rel, expect_dur) -> None:
    qos = adapted_qos(rel, dur, 7)
    assert (qos.reliability, qos.durability, qos.depth) == (expect_rel, expect_dur, 7)


# ----------------------------------------------------------------------------------------- over DDS

@pytest.fixture
def graph():
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    nodes: list[Node] = []
    executor = SingleThreadedExecutor(context=context)

    def make(name: str, **kwargs) -> Node:
        node = Node(name, context=context, **kwargs)
        nodes.append(node)
        executor.add_node(node)
        return node

    def spin_until(condition, timeout_s: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.02)
        return True

    yield make, spin_until
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)


def test_recorder_records_any_type_and_qos(tmp_path: Path, graph) -> None:
    make, spin_until = graph
    source = make('bag_test_source')
    recorder_node = make('bag_test_recorder')
    text_pub = source.create_publisher(String, '/bag_test/text', RELIABLE)
    image_pub = source.create_publisher(Image, '/bag_test/image', qos_profile_sensor_data)
    recorder = BagRecorder(recorder_node, tmp_path / 'rec', topics=['/bag_test/text', 'bag_test/image'])
    with recorder:
        assert spin_until(lambda: len(recorder.topics) == 2)
        assert spin_until(lambda: text_pub.get_subscription_count() > 0
                          and image_pub.get_subscription_count() > 0)
        for i in range(20):
            text_pub.publish(String(data=f'm{i}'))
            image_pub.publish(Image(height=1, width=4, encoding='mono8', step=4, data=bytes([i] * 4)))
            spin_until(lambda: False, 0.005)
        assert spin_until(lambda: recorder.message_counts.get('/bag_test/text', 0) == 20)
        spin_until(lambda: recorder.message_counts.get('/bag_test/image', 0) == 20, 2.0)
    counts = recorder.stop()  # idempotent after __exit__
    assert counts['/bag_test/text'] == 20
    assert 15 <= counts['/bag_test/image'] <= 20  # best effort: sensor-data QoS was adapted to
    back = [(t, m) for t, _, _, m in read_bag(tmp_path / 'rec')]
    assert [m.data for t, m in back if t == '/bag_test/text'] == [f'm{i}' for i in range(20)]
    summary = {t.name: t for t in bag_summary(tmp_path / 'rec').topics}
    assert summary['/bag_test/image'].offered_qos[0].reliability.name == 'BEST_EFFORT'
    assert summary['/bag_test/text'].offered_qos[0].reliability.name == 'RELIABLE'
    stamps = [ns for _, _, ns, _ in read_raw(tmp_path / 'rec')]
    assert stamps == sorted(stamps) and stamps[0] > 0


def test_recorder_loses_nothing_over_a_stall_of_its_executor(tmp_path: Path, graph) -> None:
    """5 s of a 100 Hz topic published while the recorder's executor does not run all reach the bag.

    A CI run lost 130 ms of /sim/ground_truth with a recorder queue of 100 (a stall of over 1 s).
    """
    make, spin_until = graph
    source = make('bag_stall_source')
    recorder_node = make('bag_stall_recorder')
    deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = source.create_publisher(String, '/bag_stall/text', deep)
    recorder = BagRecorder(recorder_node, tmp_path / 'rec', topics=['/bag_stall/text'])
    with recorder:
        assert spin_until(lambda: pub.get_subscription_count() > 0)
        for i in range(500):     # the executor does not spin: the recorder's queue holds them
            pub.publish(String(data=f'm{i}'))
        assert spin_until(lambda: recorder.message_counts.get('/bag_stall/text', 0) == 500)
    back = [m.data for t, _, _, m in read_bag(tmp_path / 'rec')]
    assert back == [f'm{i}' for i in range(500)]
    assert record_depth('std_msgs/msg/String') == RECORD_DEPTH >= 500
    assert record_depth('sensor_msgs/msg/Image') < RECORD_DEPTH


def test_player_publishes_in_order_with_remap_and_clock(tmp_path: Path, graph) -> None:
    make, spin_until = graph
    messages = sample_messages()
    write_bag(tmp_path / 'bag', messages)
    sink = make('bag_test_sink')
    got: list[Vector3Stamped] = []
    clocks: list[Clock] = []
    sink.create_subscription(Vector3Stamped, '/replayed/angles', got.append, RELIABLE)
    sink.create_subscription(Clock, '/clock', clocks.append, RELIABLE)
    player_node = make('bag_test_player')
    player = BagPlayer(player_node, tmp_path / 'bag', rate=20.0, clock_hz=100.0,
                       topics=['/vision/target_angles'], remap={'/vision/target_angles': '/replayed/angles'})
    assert player.topics == ['/vision/target_angles']
    assert spin_until(lambda: all(p.get_subscription_count() > 0 for p in player.publishers().values()))
    assert spin_until(lambda: player._clock_pub.get_subscription_count() > 0)
    started = time.monotonic()
    # step through: deterministic, each message published then received before the next
    for topic, _type, t_ns, data in player.messages():
        before = len(got)
        player.publish(topic, t_ns, data)
        assert spin_until(lambda before=before: len(got) == before + 1)
    assert time.monotonic() - started < 10.0
    assert [m.vector.y for m in got] == [pytest.approx(-0.002 * i) for i in range(10)]
    assert spin_until(lambda: len(clocks) >= 10)
    clock_ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert clock_ns[:10] == [1_000_000_000 + i * 100_000_000 for i in range(10)]


def test_player_play_paced(tmp_path: Path, graph) -> None:
    """play() in a thread, rate 10x: all messages arrive, in order; stop() ends a loop."""
    import threading
    make, spin_until = graph
    write_bag(tmp_path / 'bag', sample_messages())
    sink = make('bag_test_sink2')
    got: list[JointState] = []
    sink.create_subscription(JointState, '/pantilt/joint_states', got.append, RELIABLE)
    player = BagPlayer(make('bag_test_player2'), tmp_path / 'bag', rate=10.0, loop=True,
                       topics=['/pantilt/joint_states'])
    assert spin_until(lambda: player.publishers()['/pantilt/joint_states'].get_subscription_count() > 0)
    thread = threading.Thread(target=player.play)
    thread.start()
    try:
        assert spin_until(lambda: len(got) >= 15)
    finally:
        player.stop()
        thread.join(5.0)
    assert not thread.is_alive()
    first = [m.position[0] for m in got[:10]]
    assert first == [pytest.approx(0.1 * i) for i in range(10)]
    assert got[10].position[0] == pytest.approx(0.0)  # looped


def test_player_refuses_bad_input(tmp_path: Path, graph) -> None:
    make, _ = graph
    node = make('bag_test_player3')
    with pytest.raises(BagError):
        BagPlayer(node, tmp_path / 'none')
    write_bag(tmp_path / 'bag', sample_messages())
    with pytest.raises(ValueError, match='rate'):
        BagPlayer(node, tmp_path / 'bag', rate=0.0)
    with pytest.raises(ValueError, match='clock'):
        BagPlayer(node, tmp_path / 'bag', clock_hz=-1.0)
    bad = tmp_path / 'bad'
    shutil.copytree(tmp_path / 'bag', bad)
    _damage(bad, 'truncated')
    with pytest.raises(BagError):
        BagPlayer(node, bad)


def test_a_best_effort_publisher_seen_after_a_reliable_one_is_recorded_too(tmp_path: Path, graph) -> None:
    """The subscription adapts again (the fault suite once recorded no camera image beside a reliable one)."""
    make, spin_until = graph
    reliable_source = make('bag_readapt_reliable')
    recorder_node = make('bag_readapt_recorder')
    reliable = reliable_source.create_publisher(String, '/bag_test/mixed', RELIABLE)
    recorder = BagRecorder(recorder_node, tmp_path / 'rec', topics=['/bag_test/mixed'],
                           discovery_period_s=0.1)
    with recorder:
        assert spin_until(lambda: reliable.get_subscription_count() > 0)
        sub = recorder._subscriptions['/bag_test/mixed']
        assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE    # all it saw was reliable
        late_source = make('bag_readapt_best_effort')
        best_effort = late_source.create_publisher(String, '/bag_test/mixed', qos_profile_sensor_data)
        assert spin_until(lambda: recorder.readapted == ['/bag_test/mixed'])
        assert spin_until(lambda: best_effort.get_subscription_count() > 0
                          and reliable.get_subscription_count() > 0)
        assert recorder._subscriptions['/bag_test/mixed'].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT
        for i in range(5):
            best_effort.publish(String(data=f'b{i}'))
            reliable.publish(String(data=f'r{i}'))
            spin_until(lambda: False, 0.01)
        assert spin_until(lambda: recorder.message_counts.get('/bag_test/mixed', 0) >= 8)
    texts = [m.data for t, m in ((t, m) for t, _, _, m in read_bag(tmp_path / 'rec'))]
    assert any(x.startswith('b') for x in texts) and any(x.startswith('r') for x in texts)
