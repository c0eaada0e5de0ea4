"""Writing bags: offline from rclpy messages (:func:`write_bag`) and from the graph (:class:`BagRecorder`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from pantilt_tools.ros2cli.interfaces import InterfaceError, get_message, type_name_of

from .errors import BagError
from .qos import adapted_qos, qos_to_bag
from .writer import FLUSH_PERIOD_S, BagWriter

#: Subscription queue of the recorder, messages: 10 s of slack at 100 Hz, so a stall of the recording
#: process (a slow fsync on a loaded disk, a long callback of the runner sharing its executor) loses
#: nothing. A queue of 100 lost 130 ms of a 100 Hz topic in a CI run (a stall of over 1 s).
RECORD_DEPTH = 1000
#: ... of large messages (images: 300 KB each; 100 at 30 Hz is 3 s of slack and at most 30 MB held).
LARGE_RECORD_DEPTH = 100
LARGE_TYPES = frozenset({'sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage',
                         'sensor_msgs/msg/PointCloud2'})


def record_depth(msgtype: str) -> int:
    """The recorder's subscription depth for a topic of ``msgtype`` (messages)."""
    return LARGE_RECORD_DEPTH if msgtype in LARGE_TYPES else RECORD_DEPTH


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
    writer = BagWriter(out_dir, storage)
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

    What a kill (SIGKILL, power loss) can lose is bounded: the open chunk is written and ``fsync``-ed
    once its first message is ``flush_period_s`` old (wall time; checked on every message and by a
    steady timer) or it holds 1 MiB, so the bag on disk lags the graph by at most about
    ``flush_period_s`` plus one timer period; ``ros2 bag reindex`` rebuilds its summary and metadata.yaml.
    A failed write (disk full, file size limit) stops the recording: the subscriptions are dropped, the
    one-line reason is logged once and kept in :attr:`error`, and what was written before stays.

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
        flush_period_s: age (wall time, s) at which the open chunk is written and synced.
    """

    def __init__(self, node: Any, out_dir: str | Path, topics: list[str] | None = None,
                 storage: str = 'mcap', discovery_period_s: float = 0.1,
                 topic_types: Mapping[str, str] | None = None,
                 qos_profiles: Mapping[str, QoSProfile] | None = None,
                 flush_period_s: float = FLUSH_PERIOD_S) -> None:
        if discovery_period_s <= 0:
            raise ValueError('discovery_period_s must be > 0')
        if not flush_period_s > 0:
            raise ValueError('flush_period_s must be > 0')
        self._preset = {self._resolve_with(node, t): ty for t, ty in (topic_types or {}).items()}
        self._preset_qos = {self._resolve_with(node, t): q for t, q in (qos_profiles or {}).items()}
        if topics is not None:
            topics = list(topics) + [t for t in self._preset if t not in topics]
        self.node = node
        self._writer = BagWriter(out_dir, storage, flush_period_s=flush_period_s)
        self.path = self._writer.path
        self._wanted = None if topics is None else {self._resolve(t) for t in topics}
        self._period = discovery_period_s
        self._subscriptions: dict[str, Any] = {}
        self._timer = None
        self._flush_timer = None
        self._started = False
        self._stopped = False
        self._reported = False
        self.warnings: list[str] = []
        #: Topics subscribed again with a weaker QoS once a publisher offered only that (``_readapt``).
        self.readapted: list[str] = []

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

    @property
    def error(self) -> str | None:
        """The one-line reason the recording stopped on its own (a failed write), else None."""
        return self._writer.error

    @property
    def flushes(self) -> int:
        """Chunks written and synced so far."""
        return self._writer.flushes

    def start(self) -> BagRecorder:
        """Create the bag and start discovering and subscribing."""
        if self._started:
            return self
        from rclpy.clock import Clock, ClockType
        self._writer.open()
        self._started = True
        for topic, msgtype in self._preset.items():
            default_qos = QoSProfile(depth=record_depth(msgtype), reliability=ReliabilityPolicy.RELIABLE,
                                     durability=DurabilityPolicy.VOLATILE)
            try:
                cls = get_message(msgtype)
            except InterfaceError as err:
                raise BagError(f"topic '{topic}': {err}") from None
            self._writer.add_topic(topic, msgtype)
            self._subscribe(cls, topic, self._preset_qos.get(topic, default_qos))
        self.discover()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.node.create_timer(self._period, self.discover, clock=steady)
        self._flush_timer = self.node.create_timer(self._writer.flush_period_s / 5, self._flush_if_due,
                                                   clock=steady)
        return self

    def discover(self) -> list[str]:
        """Subscribe to every wanted topic now visible in the graph; returns the newly added ones."""
        if not self._started or self._stopped or self.error is not None:
            return []
        added = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subscriptions:
                self._readapt(topic)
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
                              [p.qos_profile.durability for p in publishers], record_depth(types[0]))
            self._writer.add_topic(topic, types[0], offered)
            self._subscribe(cls, topic, qos)
            added.append(topic)
        return added

    def _subscribe(self, cls: Any, topic: str, qos: QoSProfile) -> None:
        """A raw subscription to ``topic`` whose messages go to the bag."""
        self._subscriptions[topic] = self.node.create_subscription(
            cls, topic, lambda data, topic=topic: self._on_message(topic, data), qos, raw=True)

    def _readapt(self, topic: str) -> None:
        """Subscribe ``topic`` again, best effort or volatile, once a publisher offers only that.

        The subscription adapts to the publishers seen when it was made: a best-effort publisher seen
        only later (discovery has no order) would never be matched by a reliable subscription, and its
        messages never recorded (the fault suite's recorder once got none of the camera's images beside
        the probe's reliable publisher). It only goes down to what every publisher offers, never back.
        """
        subscription = self._subscriptions[topic]
        if subscription is None or topic in self._preset_qos:    # a QoS the user chose stays
            return
        publishers = self.node.get_publishers_info_by_topic(topic)
        if not publishers:
            return
        held = subscription.qos_profile
        needed = adapted_qos([p.qos_profile.reliability for p in publishers],
                             [p.qos_profile.durability for p in publishers], held.depth)
        weaker_reliability = (held.reliability == ReliabilityPolicy.RELIABLE
                              and needed.reliability == ReliabilityPolicy.BEST_EFFORT)
        weaker_durability = (held.durability == DurabilityPolicy.TRANSIENT_LOCAL
                             and needed.durability == DurabilityPolicy.VOLATILE)
        if not (weaker_reliability or weaker_durability):
            return
        qos = QoSProfile(history=held.history, depth=held.depth,
                         reliability=needed.reliability if weaker_reliability else held.reliability,
                         durability=needed.durability if weaker_durability else held.durability)
        cls = subscription.msg_type
        self.node.destroy_subscription(subscription)
        self._subscribe(cls, topic, qos)
        self.readapted.append(topic)
        self.node.get_logger().info(
            f"topic '{topic}': a publisher offers {qos.reliability.name.lower()}, "
            f'{qos.durability.name.lower()}: subscribed again with that QoS')

    def _warn(self, text: str) -> None:
        self.warnings.append(text)
        self.node.get_logger().warning(text)

    def _on_message(self, topic: str, data: bytes) -> None:
        try:
            self._writer.write(topic, self.node.get_clock().now().nanoseconds, data)
        except BagError:
            self._failed()

    def _flush_if_due(self) -> None:
        if self.error is not None:
            self._unsubscribe()   # the failure was seen in a subscription callback: drop them here
            return
        try:
            self._writer.flush_if_due()
        except BagError:
            self._failed()

    def _failed(self) -> None:
        """Log the failed write once; the subscriptions go at the next timer tick (or at stop())."""
        if not self._reported:
            self._reported = True
            self.node.get_logger().error(self.error)

    def _unsubscribe(self) -> None:
        timers, self._timer, self._flush_timer = (self._timer, self._flush_timer), None, None
        subscriptions = [s for s in self._subscriptions.values() if s is not None]
        self._subscriptions = dict.fromkeys(self._subscriptions)
        try:
            for timer in timers:
                if timer is not None:
                    self.node.destroy_timer(timer)
            for sub in subscriptions:
                self.node.destroy_subscription(sub)
        except Exception:  # the context may already be shut down (a signal): the bag still closes
            pass

    def stop(self) -> dict[str, int]:
        """Stop subscribing and finalise the bag (idempotent). Returns the message count per topic.

        A failure to finalise (disk full) is logged and kept in :attr:`error`, not raised: what was
        flushed before stays on disk for ``ros2 bag reindex``.
        """
        if self._started and not self._stopped:
            self._stopped = True
            try:
                self._unsubscribe()
            finally:
                try:
                    self._writer.close()
                except BagError:
                    self._failed()
        return self.message_counts

    def __enter__(self) -> BagRecorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
