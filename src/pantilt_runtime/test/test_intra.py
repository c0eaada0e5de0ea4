"""Intra-process hand-over: each raw message once, in the process before DDS; the rest of DDS unchanged."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from types import SimpleNamespace

import pytest
import rclpy
from geometry_msgs.msg import Vector3Stamped
from pantilt_runtime.executor import LowLatencyExecutor
from pantilt_runtime.intra import AWAITED_COPIES, IntraProcess, Route, compatible
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from std_msgs.msg import Bool

from pantilt_runtime import cdr

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)


@pytest.fixture
def pair(context: Context) -> Iterator[tuple[Node, Node, LowLatencyExecutor]]:
    sender, receiver = Node('intra_sender', context=context), Node('intra_receiver', context=context)
    executor = LowLatencyExecutor(context=context)
    executor.add_node(sender)
    executor.add_node(receiver)
    yield sender, receiver, executor
    executor.shutdown()
    receiver.destroy_node()
    sender.destroy_node()


def spin_until(executor: LowLatencyExecutor, done: Callable[[], bool], timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, 'condition not reached'
        executor.spin_once(timeout_sec=0.05)


def angles(i: int) -> bytes:
    return cdr.vector3_stamped(i, 0, 'camera', 0.001 * i, -0.001 * i, 0.0)


def test_each_message_arrives_once_before_its_dds_copy(pair) -> None:
    sender, receiver, executor = pair
    got: list[bytes] = []
    receiver.create_subscription(Vector3Stamped, '/intra/angles', got.append, RELIABLE, raw=True)
    pub = sender.create_publisher(Vector3Stamped, '/intra/angles', RELIABLE)
    intra = IntraProcess(executor, [sender, receiver])
    (route,) = intra.routes
    assert intra.describe() == '/intra/angles: /intra_sender -> /intra_receiver'
    spin_until(executor, lambda: pub.get_subscription_count() == 1)
    for i in range(20):
        pub.publish(angles(i))
        executor.spin_once(timeout_sec=0.0)        # the hand-over, before any wait for DDS
        assert got[-1] == angles(i) and route.delivered_in_process == i + 1
    spin_until(executor, lambda: route.copies_dropped == 20)   # the DDS copies came, and went nowhere
    executor.spin_once(timeout_sec=0.2)
    assert got == [angles(i) for i in range(20)]
    assert (route.delivered_in_process, route.copies_dropped, route.through_dds_only) == (20, 20, 0)
    assert intra.summary() == ('/intra/angles -> /intra_receiver: 20 handed over, 20 copies dropped, '
                               '0 through DDS only')


def test_a_callback_that_publishes_is_followed_at_once_by_the_receivers(pair) -> None:
    sender, receiver, executor = pair
    order: list[str] = []
    receiver.create_subscription(Vector3Stamped, '/intra/chain', lambda data: order.append('received'),
                                 RELIABLE, raw=True)
    pub = sender.create_publisher(Vector3Stamped, '/intra/chain', RELIABLE)

    def tick() -> None:
        order.append('published')
        pub.publish(angles(len(order)))
        order.append('publisher returned')

    timer = sender.create_timer(0.01, tick)
    IntraProcess(executor, [sender, receiver])
    spin_until(executor, lambda: 'published' in order)
    timer.cancel()
    assert order[:3] == ['published', 'publisher returned', 'received']   # in the same spin


def test_other_processes_and_message_objects_still_come_through_dds(pair, context: Context) -> None:
    sender, receiver, executor = pair
    got: list[bytes] = []
    receiver.create_subscription(Bool, '/intra/found', got.append, RELIABLE, raw=True)
    pub = sender.create_publisher(Bool, '/intra/found', RELIABLE)
    (route,) = IntraProcess(executor, [sender, receiver]).routes
    other = Context()                                   # another participant: what another process is
    rclpy.init(context=other)
    try:
        outsider = Node('intra_outsider', context=other)
        remote = outsider.create_publisher(Bool, '/intra/found', RELIABLE)
        spin_until(executor, lambda: pub.get_subscription_count() == remote.get_subscription_count() == 1)
        remote.publish(cdr.bool_msg(False))
        spin_until(executor, lambda: len(got) == 1)
        pub.publish(Bool(data=False))                   # an object: DDS only
        spin_until(executor, lambda: len(got) == 2)
        # the same bytes every frame (a Bool has no stamp), their DDS copies late: each one once
        for _ in range(3):
            pub.publish(cdr.bool_msg(True))
        executor.spin_once(timeout_sec=0.0)
        spin_until(executor, lambda: route.copies_dropped == 3)
        executor.spin_once(timeout_sec=0.2)
        outsider.destroy_node()
    finally:
        rclpy.try_shutdown(context=other)
    assert got == [cdr.bool_msg(False)] * 2 + [cdr.bool_msg(True)] * 3
    assert (route.delivered_in_process, route.copies_dropped, route.through_dds_only) == (3, 3, 2)


def test_only_what_dds_would_match_is_routed(pair) -> None:
    sender, receiver, executor = pair
    receiver.create_subscription(Bool, '/intra/a', lambda data: None, RELIABLE, raw=True)
    receiver.create_subscription(Bool, '/intra/b', lambda data: None, RELIABLE)              # not raw
    receiver.create_subscription(Bool, '/intra/c', lambda data, info: None, RELIABLE, raw=True)
    receiver.create_subscription(Bool, '/intra/d', lambda data: None, RELIABLE, raw=True)
    sender.create_publisher(Bool, '/intra/a', BEST_EFFORT)     # best effort to a reliable reader
    sender.create_publisher(Bool, '/intra/b', RELIABLE)
    sender.create_publisher(Bool, '/intra/c', RELIABLE)
    sender.create_publisher(Bool, '/intra/e', RELIABLE)        # another topic
    assert IntraProcess(executor, [sender, receiver]).routes == []
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    assert compatible(RELIABLE, BEST_EFFORT) and compatible(latched, RELIABLE)
    assert not compatible(BEST_EFFORT, RELIABLE) and not compatible(RELIABLE, latched)


class _Queue:
    """A stand-in for the executor's call_soon: calls kept until run."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def __call__(self, fn, *args) -> None:
        self.calls.append((fn, args))

    def run(self) -> None:
        calls, self.calls = self.calls, []
        for fn, args in calls:
            fn(*args)


def _route() -> tuple[Route, list[bytes], _Queue]:
    got: list[bytes] = []
    sub = SimpleNamespace(callback=got.append, _callback_type=Subscription.CallbackType.MessageOnly)
    queue = _Queue()
    route = Route('/t', '/receiver', ['/sender'])
    route.attach(sub, queue)
    return route, got, queue


def test_whichever_copy_comes_first_is_delivered_and_the_other_dropped() -> None:
    route, got, queue = _route()
    route.published(b'a')
    route._from_dds(b'a')              # DDS first (the hand-over is still queued)
    queue.run()
    route.published(b'b')
    queue.run()
    route._from_dds(b'b')
    assert got == [b'a', b'b'] and route.copies_dropped == 2 and route.delivered_in_process == 1


def test_copies_lost_in_transport_are_forgotten_after_a_bound() -> None:
    route, got, queue = _route()
    for i in range(AWAITED_COPIES + 50):
        route.published(i.to_bytes(4, 'little'))
    queue.run()
    assert len(got) == AWAITED_COPIES + 50
    assert len(route._order) == AWAITED_COPIES and sum(map(len, route._awaited.values())) == AWAITED_COPIES
    route._from_dds((0).to_bytes(4, 'little'))          # forgotten: taken for another process's message
    route._from_dds((AWAITED_COPIES + 49).to_bytes(4, 'little'))   # still awaited: dropped
    assert route.through_dds_only == 1 and route.copies_dropped == 1
