"""thread_priority on real node processes: every thread under SCHED_FIFO, or a warning and the default.

Without the parameter nothing changes: ``test_realtime.py`` (0 is a no-op).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CONTAINER = [sys.executable, '-m', 'pantilt_runtime.container', '--node',
             'pantilt_vision.tracker_node:TrackerNode', '--node',
             'pantilt_control.controller_node:ControllerNode', '--ros-args', '-p', 'controller:=off']
HARDWARE = [sys.executable, '-c', 'import sys; from pantilt_hw.hardware_node import main; sys.exit(main())',
            '--ros-args', '-p', 'autostart:=false']
REFUSED = 'cannot set SCHED_FIFO'


def _policies(pid: int) -> set[int]:
    out = set()
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            out.add(os.sched_getscheduler(int(tid)))
        except ProcessLookupError:
            pass
    return out


@pytest.mark.graph
@pytest.mark.parametrize('command', [CONTAINER, HARDWARE], ids=['run_node (container)', 'hardware main'])
def test_thread_priority_puts_every_thread_under_sched_fifo(command: list[str], tmp_path: Path) -> None:
    log = tmp_path / 'node.log'
    with log.open('w') as out:
        proc = subprocess.Popen([*command, '-p', 'thread_priority:=10'], stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30.0
        while True:
            assert proc.poll() is None, log.read_text()
            text = log.read_text()
            if REFUSED in text:                      # not permitted here: a warning, the node runs on
                assert 'running on the default scheduler' in text
                assert os.SCHED_FIFO not in _policies(proc.pid)
                break
            policies = _policies(proc.pid)
            if policies == {os.SCHED_FIFO}:          # set after the nodes are built: rclpy's and DDS's too
                assert len(os.listdir(f'/proc/{proc.pid}/task')) > 3
                assert os.sched_getparam(proc.pid).sched_priority == 10
                break
            assert time.monotonic() < deadline, (policies, text)
            time.sleep(0.1)                          # the process's own start-up: nothing to wait on here
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
