"""Record and play rosbag2 bags from rclpy without rosbag2_py: any message type, CDR kept as it is.

Bags are written with the rosbags library (metadata version 9, the one Jazzy's rosbag2 reads; MCAP by
default, sqlite3 on request) and are readable by ``ros2 bag``, rosbags' ``AnyReader`` and the ``mcap``
package. Recording subscribes with ``raw=True`` and writes the serialized bytes it receives, so no
per-type code exists; the message definition stored in the bag comes from rosbags' Jazzy type store or,
for a type it does not know, is generated from the rclpy class.

Public API::

    BagRecorder(node, out_dir, topics=None, storage='mcap')   # start()/stop(); a context manager
    BagPlayer(node, path, rate=1.0, clock_hz=None, loop=False, topics=None, remap=None)  # play()/stop()
    write_bag(out_dir, messages, storage='mcap')               # (topic, type, t_ns, msg) offline writer
    read_bag(path) -> Iterator[(topic, type, t_ns, msg)]       # rclpy messages

Times are integer nanoseconds: the receive time on the recording node's clock (ROS time, so a node with
``use_sim_time`` records simulated time), as rosbag2 does.
"""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from pantilt_tools.ros2cli.interfaces import InterfaceError, get_message, type_name_of

__all__ = ['BagError', 'BagPlayer', 'BagRecorder', 'BagSummary', 'bag_summary', 'read_bag',
           'read_raw', 'write_bag']

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
RECORD_DEPTH = 100        # subscription queue of the recorder (images at 30 Hz: 3 s of slack)
PLAY_DEPTH = 100          # publisher queue of the player
DEFAULT_CLOCK_HZ = 40.0   # rosbag2's default for `--clock` without a value


class BagError(Exception):
    """A bag that cannot be written, opened or read (missing, truncated, corrupt, unknown type)."""


# ------------------------------------------------------------------------------------------- type store

_TYPESTORE: Typestore | None = None
_TYPESTORE_LOCK = threading.Lock()
_IDL_TO_MSG = {'boolean': 'bool', 'octet': 'byte', 'float': 'float32', 'double': 'float64',
               'long double': 'float64', 'char': 'char', 'wchar': 'char'}


def _typestore() -> Typestore:
    global _TYPESTORE
    with _TYPESTORE_LOCK:
        if _TYPESTORE is None:
            _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
        return _TYPESTORE


def _msg_field_type(idl: str) -> tuple[str, list[str]]:
    """.msg spelling of an rclpy field type, and the message types it refers to."""
    match = re.match(r'^sequence<(.+?)(?:,\s*(\d+))?>$', idl)
    if match:
        inner, refs = _msg_field_type(match.group(1))
        return (f'{inner}[<={match.group(2)}]' if match.group(2) else f'{inner}[]'), refs
    match = re.match(r'^(.*)\[(\d+)\]$', idl)
    if match:
        inner, refs = _msg_field_type(match.group(1))
        return f'{inner}[{match.group(2)}]', refs
    if '/' in idl:
        package, name = idl.split('/')[0], idl.split('/')[-1]
        return f'{package}/{name}', [f'{package}/msg/{name}']
    return _IDL_TO_MSG.get(idl, idl), []


def ensure_type(msgtype: str) -> None:
    """Make ``msgtype`` (``pkg/msg/Type``) known to the type store, from its rclpy class if needed.

    Raises:
        BagError: the type is neither in the Jazzy store nor importable.
    """
    store = _typestore()
    if msgtype in store.types:
        return
    try:
        cls = get_message(msgtype)
    except InterfaceError as err:
        raise BagError(str(err)) from None
    lines, refs = [], []
    for field, idl in cls.get_fields_and_field_types().items():
        spelled, field_refs = _msg_field_type(idl)
        lines.append(f'{spelled} {field}')
        refs.extend(field_refs)
    for ref in refs:
        ensure_type(ref)
    with _TYPESTORE_LOCK:
        store.register(get_types_from_msg('\n'.join(lines) + '\n', msgtype))


# ------------------------------------------------------------------------------------------------- QoS

_RCL_HISTORY = {HistoryPolicy.KEEP_LAST: QosHistory.KEEP_LAST, HistoryPolicy.KEEP_ALL: QosHistory.KEEP_ALL,
                HistoryPolicy.SYSTEM_DEFAULT: QosHistory.SYSTEM_DEFAULT}
_RCL_RELIABILITY = {ReliabilityPolicy.RELIABLE: QosReliability.RELIABLE,
                    ReliabilityPolicy.BEST_EFFORT: QosReliability.BEST_EFFORT,
                    ReliabilityPolicy.SYSTEM_DEFAULT: QosReliability.SYSTEM_DEFAULT}
_RCL_DURABILITY = {DurabilityPolicy.VOLATILE: QosDurability.VOLATILE,
                   DurabilityPolicy.TRANSIENT_LOCAL: QosDurability.TRANSIENT_LOCAL,
                   DurabilityPolicy.SYSTEM_DEFAULT: QosDurability.SYSTEM_DEFAULT}
_RCL_LIVELINESS = {LivelinessPolicy.AUTOMATIC: QosLiveliness.AUTOMATIC,
                   LivelinessPolicy.MANUAL_BY_TOPIC: QosLiveliness.MANUAL_BY_TOPIC,
                   LivelinessPolicy.SYSTEM_DEFAULT: QosLiveliness.SYSTEM_DEFAULT}


def _qos_time(duration: Duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def qos_to_bag(profile: QoSProfile) -> Qos:
    """The rosbag2 (metadata v9) record of an rclpy QoS profile, e.g. a discovered publisher's."""
    return Qos(
        history=_RCL_HISTORY.get(profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=_RCL_RELIABILITY.get(profile.reliability, QosReliability.UNKNOWN),
        durability=_RCL_DURABILITY.get(profile.durability, QosDurability.UNKNOWN),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=_RCL_LIVELINESS.get(profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def adapted_qos(reliabilities: Sequence[Any], durabilities: Sequence[Any], depth: int) -> QoSProfile:
    """QoS that matches every offer, as rosbag2 adapts it.

    Reliable only if every publisher is reliable, transient-local only if every publisher is (so a
    best-effort or volatile publisher is never left unmatched); with no offer, reliable + volatile.
    """
    reliable = all(r in (ReliabilityPolicy.RELIABLE, QosReliability.RELIABLE) for r in reliabilities)
    latched = bool(durabilities) and all(
        d in (DurabilityPolicy.TRANSIENT_LOCAL, QosDurability.TRANSIENT_LOCAL) for d in durabilities)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# --------------------------------------------------------------------------------------------- writing

class _BagWriter:
    """A rosbags Writer with one connection per topic, created on the topic's first message."""

    def __init__(self, out_dir: str | Path, storage: str) -> None:
        if storage not in STORAGES:
            raise BagError(f"unknown storage '{storage}' (expected one of: {', '.join(STORAGES)})")
        self.path = Path(out_dir)
        if self.path.exists():
            raise BagError(f"output folder '{self.path}' already exists")
        if not self.path.parent.is_dir():
            raise BagError(f"parent folder of '{self.path}' does not exist")
        self._writer = Writer(self.path, version=9, storage_plugin=STORAGES[storage])
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self._open = False

    def open(self) -> None:
        try:
            self._writer.open()
        except Exception as err:
            raise BagError(f"cannot create bag '{self.path}': {err}") from None
        self._open = True

    def add_topic(self, topic: str, msgtype: str, offered: Sequence[Qos] = ()) -> None:
        with self._lock:
            if topic in self._connections or not self._open:
                return
            ensure_type(msgtype)
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=_typestore(), offered_qos_profiles=list(offered))
            self.counts[topic] = 0

    def has_topic(self, topic: str) -> bool:
        return topic in self._connections

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        with self._lock:
            if not self._open:
                return
            self._writer.write(self._connections[topic], int(t_ns), data)
            self.counts[topic] += 1

    def close(self) -> None:
        with self._lock:
            if self._open:
                self._open = False
                self._writer.close()


def exact_cdr(msg: Any) -> bytes:
    """``serialize_message(msg)`` without the trailing bytes rclpy may leave after the payload.

    rclpy's ``serialize_message`` returns its buffer at the estimated size, which can exceed the
    payload (e.g. 8 bytes of uninitialised tail for a JointState with empty velocity/effort); rosbag2
    and rclpy ignore the tail, but stricter readers (rosbags' ``deserialize_cdr``) reject it. Over DDS
    the payload arrives exact, so only the offline writer needs this: the tail is cut while the
    bytes still deserialize to an equal message.
    """
    data = serialize_message(msg)
    cls = type(msg)
    length = len(data)
    while length > 4:
        try:
            if deserialize_message(data[:length - 1], cls) != msg:
                break
        except Exception:  # the shorter buffer does not hold the message: length is exact
            break
        length -= 1
    return data[:length]


def write_bag(out_dir: str | Path, messages: Iterable[tuple[str, str, int, Any]],
              storage: str = 'mcap') -> dict[str, int]:
    """Write rclpy messages to a new bag, offline (no node, no DDS).

    Args:
        out_dir: bag folder to create; it must not exist.
        messages: (topic, ``pkg/msg/Type``, receive time in ns, rclpy message) in time order.
        storage: ``'mcap'`` or ``'sqlite3'``.

    Returns:
        Message count per topic.

    Raises:
        BagError: the folder exists, the storage or a type is unknown, a topic changes type, or a
            message is not of its declared type.
    """
    writer = _BagWriter(out_dir, storage)
    writer.open()
    types: dict[str, str] = {}
    try:
        for topic, msgtype, t_ns, msg in messages:
            if types.setdefault(topic, msgtype) != msgtype:
                raise BagError(f"topic '{topic}' written with two types: {types[topic]} and {msgtype}")
            if type_name_of(msg) != msgtype:
                raise BagError(f"message for '{topic}' is a {type_name_of(msg)}, not a {msgtype}")
            writer.add_topic(topic, msgtype)
            writer.write(topic, t_ns, exact_cdr(msg))
    finally:
        writer.close()
    return dict(writer.counts)


class BagRecorder:
    """Record topics of the ROS graph into a new bag, through ``node`` (it must be spun by the caller).

    Topic types are discovered from the graph (re-checked every ``discovery_period_s``, so topics that
    appear later are picked up); each topic gets a raw subscription whose QoS is adapted to its
    publishers, and every received message is written at once with the node's current time. ``stop()``
    (also on ``__exit__``) finalises the bag: nothing received before is lost.

    Args:
        node: the rclpy node that owns the subscriptions.
        out_dir: bag folder to create; it must not exist.
        topics: fully qualified or relative topic names; None records every topic (hidden ones excluded).
        storage: ``'mcap'`` (default) or ``'sqlite3'``.
        discovery_period_s: graph polling period, s (steady clock, also under ``use_sim_time``).
        topic_types: {topic: ``pkg/msg/Type``} subscribed at :meth:`start` without waiting for a
            publisher, so that nothing a later publisher sends is missed (implies those topics).
        qos_profiles: {topic: QoSProfile} for those pre-subscribed topics (default: reliable, depth
            100; give a best-effort profile for a best-effort publisher such as a camera).
    """

    def __init__(self, node: Any, out_dir: str | Path, topics: list[str] | None = None,
                 storage: str = 'mcap', discovery_period_s: float = 0.1,
                 topic_types: Mapping[str, str] | None = None,
                 qos_profiles: Mapping[str, QoSProfile] | None = None) -> None:
        if discovery_period_s <= 0:
            raise ValueError('discovery_period_s must be > 0')
        self._preset = {self._resolve_with(node, t): ty for t, ty in (topic_types or {}).items()}
        self._preset_qos = {self._resolve_with(node, t): q for t, q in (qos_profiles or {}).items()}
        if topics is not None:
            topics = list(topics) + [t for t in self._preset if t not in topics]
        self.node = node
        self._writer = _BagWriter(out_dir, storage)
        self.path = self._writer.path
        self._wanted = None if topics is None else {self._resolve(t) for t in topics}
        self._period = discovery_period_s
        self._subscriptions: dict[str, Any] = {}
        self._timer = None
        self._started = False
        self._stopped = False
        self.warnings: list[str] = []

    def _resolve(self, topic: str) -> str:
        return self._resolve_with(self.node, topic)

    @staticmethod
    def _resolve_with(node: Any, topic: str) -> str:
        try:
            return node.resolve_topic_name(topic)
        except Exception:
            return topic if topic.startswith('/') else '/' + topic

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return dict(self._writer.counts)

    @property
    def topics(self) -> list[str]:
        """Topics subscribed so far."""
        return sorted(self._subscriptions)

    def start(self) -> BagRecorder:
        """Create the bag and start discovering and subscribing."""
        if self._started:
            return self
        from rclpy.clock import Clock, ClockType
        self._writer.open()
        self._started = True
        default_qos = QoSProfile(depth=RECORD_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)
        for topic, msgtype in self._preset.items():
            try:
                cls = get_message(msgtype)
            except InterfaceError as err:
                raise BagError(f"topic '{topic}': {err}") from None
            self._writer.add_topic(topic, msgtype)
            self._subscriptions[topic] = self.node.create_subscription(
                cls, topic, lambda data, topic=topic: self._on_message(topic, data),
                self._preset_qos.get(topic, default_qos), raw=True)
        self.discover()
        self._timer = self.node.create_timer(self._period, self.discover,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        return self

    def discover(self) -> list[str]:
        """Subscribe to every wanted topic now visible in the graph; returns the newly added ones."""
        if not self._started or self._stopped:
            return []
        added = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions:
                continue
            if self._wanted is None:
                if any(part.startswith('_') for part in topic.split('/')):
                    continue
            elif topic not in self._wanted:
                continue
            if len(types) != 1:
                self._warn(f"topic '{topic}' has several types {types}: not recorded")
                self._subscriptions[topic] = None
                continue
            publishers = self.node.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            try:
                cls = get_message(types[0])
            except InterfaceError:
                self._warn(f"topic '{topic}': type {types[0]} is not installed: not recorded")
                self._subscriptions[topic] = None
                continue
            offered = [qos_to_bag(p.qos_profile) for p in publishers]
            qos = adapted_qos([p.qos_profile.reliability for p in publishers],
                              [p.qos_profile.durability for p in publishers], RECORD_DEPTH)
            self._writer.add_topic(topic, types[0], offered)
            self._subscriptions[topic] = self.node.create_subscription(
                cls, topic, lambda data, topic=topic: self._on_message(topic, data), qos, raw=True)
            added.append(topic)
        return added

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        self.node.get_logger().warning(text)

    def _on_message(self, topic: str, data: bytes) -> None:
        self._writer.write(topic, self.node.get_clock().now().nanoseconds, data)

    def stop(self) -> dict[str, int]:
        """Stop subscribing and finalise the bag (idempotent). Returns the message count per topic."""
        if self._started and not self._stopped:
            self._stopped = True
            try:
                if self._timer is not None:
                    self.node.destroy_timer(self._timer)
                for sub in self._subscriptions.values():
                    if sub is not None:
                        self.node.destroy_subscription(sub)
            except Exception:  # the context may already be shut down (a signal): the bag still closes
                pass
            finally:
                self._writer.close()
        return self.message_counts

    def __enter__(self) -> BagRecorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


# --------------------------------------------------------------------------------------------- reading

@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: name, type, message count, serialization format, offered QoS."""

    name: str
    msgtype: str
    count: int
    serialization_format: str
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagSummary:
    """What ``ros2 bag info`` shows."""

    path: Path
    files: tuple[str, ...]
    size_bytes: int
    storage_id: str
    ros_distro: str
    start_ns: int
    duration_ns: int
    message_count: int
    topics: tuple[TopicSummary, ...]


def _open_reader(path: str | Path) -> Reader:
    bag = Path(path)
    if not bag.exists():
        raise BagError(f"bag '{bag}' does not exist")
    if not bag.is_dir() or not (bag / 'metadata.yaml').is_file():
        raise BagError(f"'{bag}' is not a bag folder (no metadata.yaml)")
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as err:
        raise BagError(f"cannot open bag '{bag}': {_one_line(err)}") from None
    return reader


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f'{type(err).__name__}: {text[0]}' if text else type(err).__name__


def bag_summary(path: str | Path) -> BagSummary:
    """Metadata of a bag (``ros2 bag info``), from metadata.yaml after the storage opened cleanly.

    Raises:
        BagError: missing, not a bag, or unreadable.
    """
    reader = _open_reader(path)
    try:
        connections = list(reader.connections)
    finally:
        reader.close()
    import yaml
    bag = Path(path)
    try:
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        files = tuple(str(f) for f in info.get('relative_file_paths', []))
        return BagSummary(
            path=bag, files=files,
            size_bytes=sum((bag / f).stat().st_size for f in files if (bag / f).is_file()),
            storage_id=str(info.get('storage_identifier', 'unknown')),
            ros_distro=str(info.get('ros_distro') or 'unknown'),
            start_ns=int(info['starting_time']['nanoseconds_since_epoch']),
            duration_ns=int(info['duration']['nanoseconds']),
            message_count=int(info['message_count']),
            topics=tuple(
                TopicSummary(c.topic, c.msgtype, c.msgcount, c.ext.serialization_format,
                             tuple(c.ext.offered_qos_profiles))
                for c in connections))
    except Exception as err:
        raise BagError(f"cannot read metadata of bag '{bag}': {_one_line(err)}") from None


def read_raw(path: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, ``pkg/msg/Type``, receive time ns, CDR bytes) in time order.

    Raises:
        BagError: missing, not a bag, truncated or corrupt (also when found part-way through).
    """
    reader = _open_reader(path)
    try:
        wanted = None if topics is None else set(topics)
        connections = [c for c in reader.connections if wanted is None or c.topic in wanted]
        seen = dict.fromkeys((c.id for c in connections), 0)
        try:
            for connection, t_ns, data in reader.messages(connections=connections):
                seen[connection.id] += 1
                yield connection.topic, connection.msgtype, t_ns, bytes(data)
        except GeneratorExit:
            raise
        except Exception as err:  # truncated chunk, bad CRC, ...
            raise BagError(f"bag '{path}' is corrupt or truncated: {_one_line(err)}") from None
        # A damaged chunk can also vanish silently: the counts of metadata.yaml must all be there.
        short = [f'{c.topic} {seen[c.id]} of {c.msgcount}' for c in connections
                 if seen[c.id] != c.msgcount]
        if short:
            raise BagError(f"bag '{path}' is corrupt or truncated: messages read: {', '.join(short)}")
    finally:
        reader.close()


def read_bag(path: str | Path, topics: Iterable[str] | None = None
             ) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, ``pkg/msg/Type``, receive time ns, rclpy message) in time order.

    Raises:
        BagError: as :func:`read_raw`, or a type that is not installed, or bytes that do not
            deserialize as their type.
    """
    classes: dict[str, type] = {}
    for topic, msgtype, t_ns, data in read_raw(path, topics):
        if msgtype not in classes:
            try:
                classes[msgtype] = get_message(msgtype)
            except InterfaceError as err:
                raise BagError(f"topic '{topic}': {err}") from None
        try:
            msg = deserialize_message(data, classes[msgtype])
        except Exception as err:
            raise BagError(f"topic '{topic}': message at {t_ns} ns does not deserialize as "
                           f"{msgtype}: {_one_line(err)}") from None
        yield topic, msgtype, t_ns, msg


# --------------------------------------------------------------------------------------------- playing

class BagPlayer:
    """Publish a bag's messages through ``node``, at the recorded pace scaled by ``rate``.

    Publishers are created at construction (one per played topic, QoS adapted to the recorded offers),
    so a caller can wait for subscribers (:meth:`wait_for_subscribers`) before :meth:`play`. With
    ``clock_hz`` the player also publishes ``/clock`` (``rosgraph_msgs/Clock``) with the bag time, at
    that rate and right before each message, so ``use_sim_time`` nodes see the recorded time.

    Args:
        node: the rclpy node that owns the publishers (it need not be spun for playing).
        path: bag folder.
        rate: playback speed factor (> 0).
        clock_hz: /clock publishing rate, Hz; None: no /clock.
        loop: restart from the beginning at the end, until :meth:`stop`.
        topics: play only these topics (None: all).
        remap: {recorded topic: published topic}.

    Raises:
        BagError: the bag cannot be opened, or a topic's type is not installed.
        ValueError: a non-positive rate or clock rate.
    """

    def __init__(self, node: Any, path: str | Path, rate: float = 1.0, clock_hz: float | None = None,
                 loop: bool = False, topics: Sequence[str] | None = None,
                 remap: Mapping[str, str] | None = None) -> None:
        if not rate > 0:
            raise ValueError(f'rate must be > 0, got {rate}')
        if clock_hz is not None and not clock_hz > 0:
            raise ValueError(f'clock rate must be > 0, got {clock_hz}')
        self.node = node
        self.path = Path(path)
        self.rate = float(rate)
        self.clock_hz = clock_hz
        self.loop = loop
        self.remap = dict(remap or {})
        self.summary = bag_summary(self.path)
        wanted = None if topics is None else set(topics)
        self.topics = [t.name for t in self.summary.topics if wanted is None or t.name in wanted]
        self._stop = threading.Event()
        self._publishers: dict[str, Any] = {}
        for info in self.summary.topics:
            if info.name not in self.topics:
                continue
            try:
                cls = get_message(info.msgtype)
            except InterfaceError as err:
                raise BagError(f"topic '{info.name}': {err}") from None
            qos = adapted_qos([q.reliability for q in info.offered_qos],
                              [q.durability for q in info.offered_qos], PLAY_DEPTH)
            self._publishers[info.name] = node.create_publisher(
                cls, self.remap.get(info.name, info.name), qos)
        self._clock_pub = None
        if clock_hz is not None:
            from rosgraph_msgs.msg import Clock
            self._clock_pub = node.create_publisher(Clock, '/clock', QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
        self.published = 0

    def publishers(self) -> dict[str, Any]:
        """{recorded topic: publisher}."""
        return dict(self._publishers)

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Block until every publisher has a subscriber (True) or ``timeout_s`` passes (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self._publishers.values()):
                return True
            time.sleep(0.01)
        return all(p.get_subscription_count() > 0 for p in self._publishers.values())

    def publish_clock(self, t_ns: int) -> None:
        """Publish ``/clock`` = ``t_ns`` (no-op without ``clock_hz``)."""
        if self._clock_pub is None:
            return
        from rosgraph_msgs.msg import Clock
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
        self._clock_pub.publish(msg)

    def messages(self) -> Iterator[tuple[str, str, int, bytes]]:
        """The played messages, raw, in bag order (one pass)."""
        return read_raw(self.path, self.topics)

    def publish(self, topic: str, t_ns: int, data: bytes) -> None:
        """Publish one recorded message (and /clock first, when enabled): the step of :meth:`play`."""
        self.publish_clock(t_ns)
        self._publishers[topic].publish(data)
        self.published += 1

    def play(self) -> int:
        """Play the bag (blocking) until its end, or forever with ``loop``, or until :meth:`stop`.

        Returns:
            Number of messages published.
        """
        while not self._stop.is_set():
            self._play_once()
            if not self.loop:
                break
        return self.published

    def _play_once(self) -> None:
        wall0 = None
        bag0 = None
        clock_period_ns = None if self.clock_hz is None else int(1e9 / self.clock_hz)
        next_clock = None
        for topic, _msgtype, t_ns, data in self.messages():
            if wall0 is None:
                wall0, bag0 = time.monotonic(), t_ns
                next_clock = t_ns
            # wait until the message is due, publishing /clock on its cadence meanwhile
            while not self._stop.is_set():
                now_bag = bag0 + int((time.monotonic() - wall0) * 1e9 * self.rate)
                if now_bag >= t_ns:
                    break
                if clock_period_ns is not None and now_bag >= next_clock:
                    self.publish_clock(now_bag)
                    next_clock = now_bag + clock_period_ns
                due_wall = (t_ns - now_bag) / 1e9 / self.rate
                if clock_period_ns is not None:
                    due_wall = min(due_wall, max(0.0, (next_clock - now_bag) / 1e9 / self.rate))
                self._stop.wait(min(due_wall, 0.1))
            if self._stop.is_set():
                return
            self.publish(topic, t_ns, data)

    def stop(self) -> None:
        """Make :meth:`play` return (from another thread or a signal handler)."""
        self._stop.set()

    @property
    def stopped(self) -> bool:
        """True once :meth:`stop` was called."""
        return self._stop.is_set()

    def destroy(self) -> None:
        """Destroy the publishers."""
        for pub in self._publishers.values():
            self.node.destroy_publisher(pub)
        if self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
        self._publishers.clear()
        self._clock_pub = None
