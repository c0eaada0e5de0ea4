"""The ``main()`` of a pantilt node: init, build, spin on the low-latency executor, a clean teardown."""

from __future__ import annotations

import signal
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from pantilt_runtime.allocator import keep_large_buffers
from pantilt_runtime.executor import LowLatencyExecutor
from pantilt_runtime.intra import IntraProcess
from pantilt_runtime.realtime import configure_sched_fifo, process_thread_priority

__all__ = ['run_node']


def run_node(build: Callable[[], Node | Sequence[Node]], args: list[str] | None = None, *, name: str,
             config_errors: tuple[type[BaseException], ...] = (ValueError,),
             what: str = 'invalid parameters', intra_process: bool = False) -> int:
    """Run the node (or nodes, all on one executor) ``build()`` makes until shutdown; the exit code.

    Args:
        build: makes the node or nodes (after ``rclpy.init``); raises one of ``config_errors`` when the
            parameters cannot be used.
        args: command-line arguments for ``rclpy.init`` (``None``: ``sys.argv``).
        name: logger name for a refusal at start.
        config_errors: exceptions meaning "refused at start": logged as ``{what}: {reason}``, exit 1.
        what: how the refusal is worded in the log.
        intra_process: hand raw messages between the nodes over in the process
            (``pantilt_runtime.intra``), the routes logged at start and their counts at exit.

    The process's threads go under SCHED_FIFO when a node's ``thread_priority`` parameter asks for it (the
    highest of the nodes'; ``pantilt_runtime.realtime``), with a warning when that is not permitted.

    A signal during construction or spin is a clean stop (exit 0), also when the construction fails
    because the signal shut the context down under it. A second Ctrl-C during the teardown
    (a terminal and a launcher both signalling) is ignored, so it cannot break the teardown.
    """
    keep_large_buffers()
    rclpy.init(args=args)
    nodes: list[Node] = []
    executor = None
    intra: IntraProcess | None = None
    code = 0
    try:
        built = build()
        nodes = list(built) if isinstance(built, Sequence) else [built]
        refused = configure_sched_fifo(process_thread_priority(nodes))
        if refused and nodes:
            nodes[0].get_logger().warning(refused)
        executor = LowLatencyExecutor()
        for node in nodes:
            executor.add_node(node)
        if intra_process and nodes:
            intra = IntraProcess(executor, nodes)
            nodes[0].get_logger().info('intra-process: ' + (intra.describe() or 'no routes'))
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except config_errors as exc:
        if rclpy.ok():
            rclpy.logging.get_logger(name).error(f'{what}: {exc}')
            code = 1
        # else: the context went down under the construction (a signal), whatever it raised: a clean stop
    except Exception:
        if rclpy.ok():
            raise
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if executor is not None:
            executor.shutdown()
        if intra is not None and intra.routes:
            nodes[0].get_logger().info('intra-process, at exit: ' + intra.summary())
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    return code
