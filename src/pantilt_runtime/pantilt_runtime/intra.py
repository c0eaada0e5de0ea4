"""Intra-process delivery: raw messages between nodes of one process handed over without waiting for DDS.

rclpy has no intra-process communication: a message from one node of a process to another goes through
DDS, and the subscriber's executor takes it only after Fast DDS has delivered it within the process and
woken the executor's wait (0.2–0.3 ms per message on this project's machines, ``docs/latency.md`` § 17).
:class:`IntraProcess` does what rclcpp's ``use_intra_process_comms`` does, for the raw (CDR bytes)
subscriptions the pantilt nodes use on their hot path:

- a *route* joins a publisher and a raw subscription of the nodes on one :class:`LowLatencyExecutor` when
  DDS would match them too: the same topic name and message type, and compatible reliability and
  durability;
- a ``publish`` of ``bytes`` on a routed publisher still goes to DDS (every other process, bags, ``ros2
  topic echo`` see it as before) and also queues the bytes for each routed subscription: the executor
  runs that subscription's callback right after the callback that published returns, before it waits
  again (``LowLatencyExecutor.call_soon``);
- the subscription's own DDS copy of that message arrives later and is dropped (counted), so each
  message reaches the callback once, by whichever copy comes first. Messages from other processes arrive
  through DDS as before. A DDS message carrying the same bytes as one of this process's not yet matched to
  its copy is taken for that copy (the same bytes: nothing is lost to the callback).

A publish of a message object (not bytes) is not routed: DDS delivers it, once, as before. A subscription
whose callback takes the message info as well is not routed either.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

__all__ = ['IntraProcess', 'Route', 'compatible']

#: Own messages whose DDS copy is awaited, per route, at most (older ones are forgotten: a copy lost in
#: transport leaves its entry behind until then).
AWAITED_COPIES = 256


def compatible(publisher: QoSProfile, subscription: QoSProfile) -> bool:
    """Whether DDS would match a publisher and a subscription of these QoS (reliability, durability)."""
    if (publisher.reliability == ReliabilityPolicy.BEST_EFFORT
            and subscription.reliability == ReliabilityPolicy.RELIABLE):
        return False
    return not (publisher.durability == DurabilityPolicy.VOLATILE
                and subscription.durability == DurabilityPolicy.TRANSIENT_LOCAL)


class _Sent:
    """One message published in this process for one route: delivered yet, matched to its DDS copy yet."""

    __slots__ = ('data', 'delivered', 'matched')

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.delivered = False
        self.matched = False


@dataclass
class Route:
    """A raw subscription fed by publishers of its own process; counts of what took which way."""

    topic: str
    subscriber: str
    publishers: list[str] = field(default_factory=list)
    delivered_in_process: int = 0     # messages handed over in the process
    copies_dropped: int = 0           # their second copies (DDS's, or the hand-over after DDS's)
    through_dds_only: int = 0         # messages from other processes, or published as objects

    def __post_init__(self) -> None:
        self._callback: Callable[[bytes], Any] | None = None
        self._soon: Callable[..., None] | None = None
        self._awaited: dict[bytes, deque[_Sent]] = {}
        self._order: deque[_Sent] = deque()
        self._lock = threading.Lock()

    def attach(self, subscription: Subscription, call_soon: Callable[..., None]) -> None:
        self._callback = subscription.callback
        self._soon = call_soon
        subscription.callback = self._from_dds

    def published(self, data: bytes) -> None:
        """A publisher of this process published ``data`` (its DDS copy is on the way)."""
        sent = _Sent(data)
        with self._lock:
            self._awaited.setdefault(data, deque()).append(sent)
            self._order.append(sent)
            while len(self._order) > AWAITED_COPIES:
                old = self._order.popleft()
                if not old.matched:
                    waiting = self._awaited[old.data]
                    waiting.popleft()            # the oldest of its bytes is the oldest of them all
                    if not waiting:
                        del self._awaited[old.data]
        self._soon(self._hand_over, sent)

    def _hand_over(self, sent: _Sent) -> None:
        with self._lock:
            first = not sent.delivered
            sent.delivered = True
            if first:
                self.delivered_in_process += 1
            else:
                self.copies_dropped += 1
        if first:
            self._callback(sent.data)

    def _from_dds(self, data: bytes) -> None:
        with self._lock:
            waiting = self._awaited.get(data)
            if waiting:
                sent = waiting.popleft()
                sent.matched = True
                if not waiting:
                    del self._awaited[data]
                first = not sent.delivered
                sent.delivered = True
                if not first:
                    self.copies_dropped += 1
            else:
                first = True
                self.through_dds_only += 1
        if first:
            self._callback(data)


class IntraProcess:
    """The routes among ``nodes`` (all spun by ``executor``), installed on construction.

    ``executor`` must offer ``call_soon(callback, *args)`` (:class:`LowLatencyExecutor` does). Build it
    after the nodes have made their publishers and subscriptions; ones made later are not routed.
    """

    def __init__(self, executor: Any, nodes: Sequence[Node]) -> None:
        self.routes: list[Route] = []
        subscriptions = [(node, s) for node in nodes for s in node.subscriptions
                         if s.raw and s._callback_type is Subscription.CallbackType.MessageOnly]
        feeds: dict[int, tuple[Publisher, list[Route]]] = {}   # by id(): a publisher and what it feeds
        for sub_node, sub in subscriptions:
            route = Route(sub.topic_name, sub_node.get_fully_qualified_name())
            for pub_node in nodes:
                for pub in pub_node.publishers:
                    if (pub.topic_name == sub.topic_name and pub.msg_type is sub.msg_type
                            and compatible(pub.qos_profile, sub.qos_profile)):
                        route.publishers.append(pub_node.get_fully_qualified_name())
                        feeds.setdefault(id(pub), (pub, []))[1].append(route)
            if route.publishers:
                route.attach(sub, executor.call_soon)
                self.routes.append(route)
        for pub, routes in feeds.values():
            _feed(pub, routes)

    def describe(self) -> str:
        """The routes on one line: topic, publishing nodes → subscribing node, each."""
        return '; '.join(f'{r.topic}: {", ".join(r.publishers)} -> {r.subscriber}' for r in self.routes)

    def summary(self) -> str:
        """Each route's counts on one line: handed over, second copies dropped, through DDS only."""
        return '; '.join(f'{r.topic} -> {r.subscriber}: {r.delivered_in_process} handed over, '
                         f'{r.copies_dropped} copies dropped, {r.through_dds_only} through DDS only'
                         for r in self.routes)


def _feed(publisher: Publisher, routes: list[Route]) -> None:
    """Make ``publisher.publish`` of bytes also hand them to ``routes`` (after DDS has them)."""
    publish = publisher.publish

    def publish_and_hand_over(msg: Any) -> None:
        publish(msg)
        if isinstance(msg, bytes):
            for route in routes:
                route.published(msg)

    publisher.publish = publish_and_hand_over
