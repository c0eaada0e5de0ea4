"""LowLatencyExecutor: every kind of entity is served, in one thread, and it stops cleanly."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from pantilt_runtime.executor import LowLatencyExecutor
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header, String
from std_srvs.srv import SetBool

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def node(context: Context) -> Iterator[Node]:
    n = Node('lle_test', context=context)
    yield n
    n.destroy_node()


@pytest.fixture
def executor(context: Context, node: Node) -> Iterator[LowLatencyExecutor]:
    ex = LowLatencyExecutor(context=context)
    ex.add_node(node)
    yield ex
    ex.shutdown()


def spin_until(executor: LowLatencyExecutor, done: Callable[[], bool], timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < end, 'condition not reached'
        executor.spin_once(timeout_sec=0.1)


def test_subscription_gets_messages_in_order(node: Node, executor: LowLatencyExecutor) -> None:
    got: list[str] = []
    node.create_subscription(String, 'lle_chatter', lambda m: got.append(m.data), QOS)
    pub = node.create_publisher(String, 'lle_chatter', QOS)
    spin_until(executor, lambda: pub.get_subscription_count() == 1)
    for i in range(5):
        pub.publish(String(data=str(i)))
    spin_until(executor, lambda: len(got) == 5)
    assert got == ['0', '1', '2', '3', '4']


def test_raw_subscription_and_info_callback(node: Node, executor: LowLatencyExecutor) -> None:
    raw: list[bytes] = []
    infos: list[object] = []
    node.create_subscription(Header, 'lle_raw', raw.append, QOS, raw=True)
    node.create_subscription(Header, 'lle_raw', lambda m, info: infos.append(info), QOS)
    pub = node.create_publisher(Header, 'lle_raw', QOS)
    spin_until(executor, lambda: pub.get_subscription_count() == 2)
    pub.publish(Header(frame_id='x'))
    spin_until(executor, lambda: raw and infos)
    assert isinstance(raw[0], bytes) and raw[0].endswith(b'x\x00')
    assert 'source_timestamp' in infos[0]


def test_timer_fires_and_cancel_stops_it(node: Node, executor: LowLatencyExecutor) -> None:
    ticks: list[float] = []
    timer = node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    spin_until(executor, lambda: len(ticks) >= 5)
    timer.cancel()
    n = len(ticks)
    end = time.monotonic() + 0.1
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
    assert len(ticks) == n


def test_service_and_client_future(node: Node, executor: LowLatencyExecutor) -> None:
    node.create_service(SetBool, 'lle_srv', lambda req, resp: setattr(resp, 'success', not req.data) or resp)
    client = node.create_client(SetBool, 'lle_srv')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(SetBool.Request(data=False))
    done_callbacks: list[bool] = []
    future.add_done_callback(lambda f: done_callbacks.append(f.result().success))
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.done() and future.result().success is True
    spin_until(executor, lambda: done_callbacks == [True])


def test_coroutine_callbacks_run_as_tasks(node: Node, executor: LowLatencyExecutor) -> None:
    node.create_service(SetBool, 'lle_srv2', lambda req, resp: setattr(resp, 'message', 'ok') or resp)
    client = node.create_client(SetBool, 'lle_srv2')
    results: list[str] = []

    async def tick() -> None:
        timer.cancel()
        response = await client.call_async(SetBool.Request(data=True))   # awaits inside a callback
        results.append(response.message)

    assert client.wait_for_service(timeout_sec=5.0)
    timer = node.create_timer(0.01, tick)
    spin_until(executor, lambda: results == ['ok'])


def test_async_service_callback(node: Node, executor: LowLatencyExecutor) -> None:
    async def serve(req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        resp.success = req.data
        return resp

    node.create_service(SetBool, 'lle_async_srv', serve)
    client = node.create_client(SetBool, 'lle_async_srv')
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(SetBool.Request(data=True))
    executor.spin_until_future_complete(future, timeout_sec=5.0)
    assert future.result().success is True


def test_guard_condition_and_task(node: Node, executor: LowLatencyExecutor) -> None:
    fired: list[str] = []
    gc = node.create_guard_condition(lambda: fired.append('gc'))
    gc.trigger()
    spin_until(executor, lambda: fired == ['gc'])
    task = executor.create_task(lambda: fired.append('task') or 42)
    spin_until(executor, task.done)
    assert task.result() == 42 and fired == ['gc', 'task']


def test_entities_created_and_destroyed_while_spinning(node: Node, executor: LowLatencyExecutor) -> None:
    got: list[str] = []
    pub = node.create_publisher(String, 'lle_dyn', QOS)
    holder: dict[str, object] = {}

    def on_msg(msg: String) -> None:
        got.append(msg.data)
        node.destroy_subscription(holder['sub'])    # destroyed from its own callback

    holder['sub'] = node.create_subscription(String, 'lle_dyn', on_msg, QOS)
    spin_until(executor, lambda: pub.get_subscription_count() == 1)
    pub.publish(String(data='a'))
    pub.publish(String(data='b'))
    spin_until(executor, lambda: got)
    for _ in range(5):
        executor.spin_once(timeout_sec=0.02)
    assert got == ['a']
    later: list[str] = []
    node.create_subscription(String, 'lle_dyn', lambda m: later.append(m.data), QOS)
    spin_until(executor, lambda: pub.get_subscription_count() == 1)
    pub.publish(String(data='c'))
    spin_until(executor, lambda: later == ['c'])


def test_removed_node_is_not_served(context: Context, executor: LowLatencyExecutor) -> None:
    other = Node('lle_other', context=context)
    ticks: list[int] = []
    other.create_timer(0.005, lambda: ticks.append(1))
    executor.add_node(other)
    spin_until(executor, lambda: len(ticks) >= 2)
    executor.remove_node(other)
    n = len(ticks)
    for _ in range(5):
        executor.spin_once(timeout_sec=0.02)
    assert len(ticks) == n
    other.destroy_node()


def test_callback_exception_propagates(node: Node, executor: LowLatencyExecutor) -> None:
    def boom() -> None:
        raise RuntimeError('boom')

    node.create_timer(0.001, boom)
    with pytest.raises(RuntimeError, match='boom'):
        spin_until(executor, lambda: False, timeout_s=5.0)


def test_context_shutdown_ends_spin(context: Context, node: Node, executor: LowLatencyExecutor) -> None:
    node.create_timer(0.01, lambda: rclpy.try_shutdown(context=context))
    executor.spin()                          # returns once the context is shut down, as rclpy's does
    assert not context.ok()
    with pytest.raises(ExternalShutdownException):
        executor.spin_once(timeout_sec=0.1)


def test_shutdown_returns_from_spin_once(node: Node, executor: LowLatencyExecutor) -> None:
    executor.shutdown()
    start = time.monotonic()
    executor.spin_once(timeout_sec=1.0)      # no wait after shutdown
    assert time.monotonic() - start < 0.5


def test_qos_events_are_served_though_not_in_every_wait(node: Node, executor: LowLatencyExecutor) -> None:
    from pantilt_runtime.executor import EVENT_PERIOD_S
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.qos import DurabilityPolicy

    offered: list[object] = []
    requested: list[object] = []
    node.create_publisher(String, 'qos_topic', QoSProfile(depth=1, durability=DurabilityPolicy.VOLATILE),
                          event_callbacks=PublisherEventCallbacks(incompatible_qos=offered.append))
    node.create_subscription(
        String, 'qos_topic', lambda m: None,
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),   # asks more than is offered
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=requested.append))
    spin_until(executor, lambda: offered and requested)
    assert offered[0].total_count >= 1 and requested[0].total_count >= 1
    # a blocking spin comes back to look at the events: a spin_once without work returns
    start = time.monotonic()
    executor.spin_once(timeout_sec=None)
    assert time.monotonic() - start < 10 * EVENT_PERIOD_S



def test_a_construction_cut_short_by_sigint_leaves_no_traceback(context: Context, monkeypatch) -> None:
    import gc
    import sys

    import rclpy.executors

    unraisable: list[object] = []
    monkeypatch.setattr(sys, 'unraisablehook', unraisable.append)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rclpy.executors, 'SignalHandlerGuardCondition', interrupted)
    with pytest.raises(KeyboardInterrupt):
        LowLatencyExecutor(context=context)
    gc.collect()
    assert unraisable == []
