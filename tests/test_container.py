"""The vision/control container: both nodes in one process, on one executor, over DDS like the others."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from pantilt_runtime.container import node_class, parse
from pantilt_runtime.executor import LowLatencyExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool

NODES = ['--node', 'pantilt_vision.tracker_node:TrackerNode', '--node',
         'pantilt_control.controller_node:ControllerNode']


@pytest.mark.parametrize('spec, reason', [
    ('pantilt_vision.tracker_node', 'MODULE:CLASS expected'),
    ('no_such_module:Thing', 'cannot import'),
    ('pantilt_vision.tracker_node:main', 'no rclpy Node class'),
    ('pantilt_vision.tracker_node:Nope', 'no rclpy Node class'),
])
def test_bad_node_specs_are_refused_with_the_reason(spec: str, reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        node_class(spec)


def test_a_node_rename_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        parse(['container', *NODES, '--ros-args', '-r', '__node:=x'])
    assert exc.value.code == 2 and 'every node of the process' in capsys.readouterr().err
    classes, intra = parse(['container', *NODES])
    assert [c.__name__ for c in classes] == ['TrackerNode', 'ControllerNode'] and intra
    assert parse(['container', *NODES, '--no-intra-process'])[1] is False


@pytest.mark.graph
def test_container_runs_both_nodes_and_stops_cleanly() -> None:
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    proc = subprocess.Popen([sys.executable, '-m', 'pantilt_runtime.container', *NODES, '--ros-args', '-p',
                             'controller:=off'], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('container_probe', context=context)
    try:
        deadline = time.monotonic() + 30.0
        names: set[str] = set()
        while not {'tracker', 'controller'} <= names:
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, f'nodes seen: {sorted(names)}'
            time.sleep(0.2)                  # discovery runs in DDS threads: nothing to spin
            names = set(node.get_node_names())
        # spinning: the controller answers its service (the nodes are built, the executor runs)
        client = node.create_client(SetBool, '/controller/enable')
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(SetBool.Request(data=True))
        executor = LowLatencyExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=20.0)
        assert future.done() and future.result().success
        executor.shutdown()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
