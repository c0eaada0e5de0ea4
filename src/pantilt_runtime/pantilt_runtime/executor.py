"""A single-threaded rclpy executor with a short path from a ready entity to its callback.

rclpy's ``SingleThreadedExecutor`` (Jazzy, rclpy 7.1) rebuilds its wait set through an ``ExitStack`` on
every wait, creates a timer for each timeout, wraps each callback in a ``Task`` around a coroutine and
triggers its own guard condition twice per callback, so every callback costs a second, empty wait. On this
project's 2-core machines that is about 0.5–1 ms of wall time per hop (``docs/latency.md``).

:class:`LowLatencyExecutor` keeps rclpy's semantics for what a single-threaded node uses, with less on the
path:

- the entity lists are gathered once and again only after a node's entities change (rclpy wakes the
  executor on every create/destroy) or a node is added or removed;
- one wait serves every entity found ready, subscriptions first (a message is not held up behind a
  timer), then timers, services, clients, guard conditions and waitables (QoS events and the like);
- plain callbacks are called directly; coroutine callbacks, waitables' ``execute`` and futures' done
  callbacks run as rclpy ``Task`` objects, resumed on later spins as ``SingleThreadedExecutor`` does.

Callback groups have nothing to arbitrate in one thread and are not consulted. Entities are to be created
and destroyed from the spinning thread, or while it does not spin (as in rclpy's examples); one destroyed
by a callback is not called again in that spin.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from rclpy.client import Client
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, TimeoutObject
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.task import Future, Task
from rclpy.timer import Timer
from rclpy.waitable import NumberOfEntities, Waitable

__all__ = ['LowLatencyExecutor']


def _timeout_ns(timeout_sec: float | TimeoutObject | None) -> int:
    """Rcl's timeout: -1 blocks, 0 polls, else nanoseconds."""
    if isinstance(timeout_sec, TimeoutObject):
        timeout_sec = timeout_sec.timeout
    if timeout_sec is None or timeout_sec < 0:
        return -1
    return int(timeout_sec * 1e9)


class _Plan:
    """The entities waited on, in wait-set order, and a wait set sized for them."""

    def __init__(self, executor: LowLatencyExecutor, context: Context) -> None:
        self.subscriptions: list[Subscription] = []
        self.timers: list[Timer] = []
        self.services: list[Service] = []
        self.clients: list[Client] = []
        self.guards: list[GuardCondition] = []
        self.waitables: list[Waitable] = []
        for node in executor.get_nodes():
            self.subscriptions.extend(node.subscriptions)
            self.timers.extend(node.timers)
            self.services.extend(node.services)
            self.clients.extend(node.clients)
            self.guards.extend(node.guards)
            self.waitables.extend(node.waitables)
        # the executor's own guards last: an index below node_guards is a node's guard condition
        self.node_guards = len(self.guards)
        self.guards.extend(g for g in (executor._guard, executor._sigint_gc) if g is not None)
        count = NumberOfEntities(len(self.subscriptions), len(self.guards), len(self.timers),
                                 len(self.clients), len(self.services))
        for waitable in self.waitables:
            count += waitable.get_num_entities()
        self.wait_set = _rclpy.WaitSet(
            count.num_subscriptions, count.num_guard_conditions, count.num_timers, count.num_clients,
            count.num_services, count.num_events, context.handle)
        self.coroutine = {id(e): inspect.iscoroutinefunction(e.callback)
                          for e in (*self.subscriptions, *self.timers, *self.services, *self.guards)
                          if getattr(e, 'callback', None) is not None}


class LowLatencyExecutor(Executor):
    """Runs callbacks in the thread that calls :meth:`spin` / :meth:`spin_once` (see the module docstring).

    ``spin_once`` waits once (at most ``timeout_sec``, s; ``None`` or negative blocks) and then runs every
    callback that wait found ready, unlike ``SingleThreadedExecutor``, which runs one.
    """

    def __init__(self, *, context: Context | None = None) -> None:
        super().__init__(context=context)
        self._plan: _Plan | None = None

    # -- keeping the plan current ---------------------------------------------------------------------
    def wake(self) -> None:
        """Entities were created or destroyed: gather them again before the next wait."""
        self._plan = None
        super().wake()

    def add_node(self, node: Any) -> bool:
        added = super().add_node(node)
        self._plan = None
        return added

    def remove_node(self, node: Any) -> None:
        super().remove_node(node)
        self._plan = None

    # -- spinning -------------------------------------------------------------------------------------
    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait for work (at most ``timeout_sec``, s) and run all of it."""
        self._spin_once_impl(timeout_sec)

    def spin_once_until_future_complete(self, future: Future,
                                        timeout_sec: float | TimeoutObject | None = None) -> None:
        """As :meth:`spin_once`; the wait ends when ``future`` completes."""
        future.add_done_callback(lambda _: self.wake())
        self._spin_once_impl(timeout_sec, future.done)

    def _spin_once_impl(self, timeout_sec: float | TimeoutObject | None,
                        done: Callable[[], bool] = lambda: False) -> None:
        self._run_tasks()  # tasks resumed on every spin, as rclpy's executors do
        if self._is_shutdown or done():
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        plan = self._plan
        if plan is None:
            plan = self._plan = _Plan(self, self._context)
        if not self._fill(plan):
            self._plan = None  # an entity went away since the plan was made: make it again next time
            return
        with self._work_tracker:
            plan.wait_set.wait(_timeout_ns(timeout_sec))
            if self._is_shutdown:
                return
            if not self._context.ok():
                raise ExternalShutdownException()
            self._dispatch(plan)
        self._run_tasks()

    def _fill(self, plan: _Plan) -> bool:
        """Put the plan's handles into its wait set; False if one was destroyed."""
        ws = plan.wait_set
        ws.clear_entities()
        try:
            for sub in plan.subscriptions:
                ws.add_subscription(sub.handle)
            for tmr in plan.timers:
                ws.add_timer(tmr.handle)
            for srv in plan.services:
                ws.add_service(srv.handle)
            for cli in plan.clients:
                ws.add_client(cli.handle)
            for gc in plan.guards:
                ws.add_guard_condition(gc.handle)
            for waitable in plan.waitables:
                waitable.add_to_wait_set(ws)
        except InvalidHandle:
            return False
        return True

    def _call(self, plan: _Plan, entity: Any, *args: Any) -> Any:
        if plan.coroutine.get(id(entity)):
            self.create_task(entity.callback, *args)
            return None
        return entity.callback(*args)

    def _dispatch(self, plan: _Plan) -> None:
        """Run the callback of every entity the wait found ready (stop if the plan went stale)."""
        ws = plan.wait_set
        for i, sub in enumerate(plan.subscriptions):
            if ws.is_ready('subscription', i) and self._plan is plan:
                try:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    continue
                if taken is not None:
                    if sub._callback_type is Subscription.CallbackType.MessageOnly:
                        self._call(plan, sub, taken[0])
                    else:
                        self._call(plan, sub, *taken)
        for i, tmr in enumerate(plan.timers):
            if ws.is_ready('timer', i) and self._plan is plan:
                try:
                    if not tmr.handle.is_timer_ready():  # rcl reports cancelled timers ready
                        continue
                    tmr.handle.call_timer()
                except InvalidHandle:
                    continue
                self._call(plan, tmr)
        for i, srv in enumerate(plan.services):
            if ws.is_ready('service', i) and self._plan is plan:
                try:
                    request, header = srv.handle.service_take_request(srv.srv_type.Request)
                except InvalidHandle:
                    continue
                if header is None:
                    continue
                if plan.coroutine.get(id(srv)):
                    self.create_task(self._serve_async, srv, request, header)
                else:
                    srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
        for i, cli in enumerate(plan.clients):
            if ws.is_ready('client', i) and self._plan is plan:
                try:
                    header, response = cli.handle.take_response(cli.srv_type.Response)
                except InvalidHandle:
                    continue
                if header is None:
                    continue
                try:
                    future = cli.get_pending_request(header.request_id.sequence_number)
                except KeyError:
                    continue  # the request was cancelled
                future._set_executor(self)
                future.set_result(response)
        for i, gc in enumerate(plan.guards[:plan.node_guards]):
            # a trigger is consumed by the wait that saw it: called even when the plan went stale
            if ws.is_ready('guard_condition', i) and gc.callback is not None:
                self._call(plan, gc)
        for waitable in plan.waitables:
            if self._plan is plan and waitable.is_ready(ws):
                data = waitable.take_data()
                for future in waitable._futures:
                    future._set_executor(self)
                self._run(Task(waitable.execute, (data,), executor=self))

    async def _serve_async(self, srv: Service, request: Any, header: Any) -> None:
        response = await srv.callback(request, srv.srv_type.Response())
        srv.send_response(response, header)

    def _run(self, task: Task) -> None:
        """Run ``task`` now; keep it for later spins if it is waiting on something."""
        task()
        if not task.done():
            with self._tasks_lock:
                self._tasks.append((task, None, None))
        elif task.exception() is not None:
            raise task.exception()

    def _run_tasks(self) -> None:
        """Resume the pending tasks, oldest first."""
        with self._tasks_lock:
            tasks = [t for t, _, _ in self._tasks if not t.done()]
            self._tasks = [(t, None, None) for t in tasks]
        for task in tasks:
            if not task.executing():
                task()
                if task.done() and task.exception() is not None:
                    raise task.exception()
        with self._tasks_lock:
            self._tasks = [entry for entry in self._tasks if not entry[0].done()]
