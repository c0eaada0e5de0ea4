"""The live closed loop the fault cases run against: one launch per node, so each can be killed and restarted.

The nodes are those of ``ros2_ws/launch/sim_closed_loop.py`` (hardware with the ``sim`` backend, tracker,
controller, disturbance), each with its ``ros2_ws/config/<node>.yaml``, the disturbance preset and the
overrides given, on the wall clock (or the simulator owning time without lock-step: ``sim_time``), each in
a ``Launch`` of its own (the launch library's supervision, parent-death signal and shared-memory clean-up),
its output in ``<directory>/<node>.log``. A node that exits without having been killed here is a crash.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

from pantilt_tools.launch import Launch, LaunchError, Node, free_domain_id
from pantilt_tools.launch.graph import (
    controller_node,
    disturbance_node,
    hardware_node,
    resolve_preset,
    tracker_node,
)

__all__ = ['NODE_NAMES', 'FaultGraph', 'FaultGraphError', 'GraphSettings']

#: The loop's nodes, in start order.
NODE_NAMES = ('hardware', 'tracker', 'controller', 'disturbance')


class FaultGraphError(RuntimeError):
    """The graph could not be started or driven (the message says which node and why)."""


@dataclass(frozen=True)
class GraphSettings:
    """What loop runs.

    Attributes:
        preset: disturbance preset (``ros2_ws/config/disturbance/<preset>.yaml``).
        controller: ``asc``, ``avc`` or ``off``.
        sim_time: the simulator owns time (``/clock``, at ``real_time_factor`` 1, no lock-step); False:
            the wall clock.
        enabled: control on from the start (False: switched on through ``/controller/enable``).
        thread_priority: SCHED_FIFO priority of the nodes (0: the default scheduler).
        overrides: ``{node: {parameter: value}}`` on top of the files (``-p`` arguments).
    """

    preset: str = 'yaw-0.5'
    controller: str = 'asc'
    sim_time: bool = False
    enabled: bool = True
    thread_priority: int = 0
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)


def _p(name: str, value: Any) -> list[str]:
    text = ('true' if value else 'false') if isinstance(value, bool) else str(value)
    return ['-p', f'{name}:={text}']


class FaultGraph:
    """The four node processes, each in its own launch (see the module docstring).

    Args:
        directory: where the node logs go (created).
        settings: the loop.
        domain_id: ROS domain (None: a free one).

    Attributes:
        kills: ``(node, wall time, signal)`` of every signal sent here.
    """

    def __init__(self, directory: str | Path, settings: GraphSettings = GraphSettings(),
                 domain_id: int | None = None) -> None:
        """Nothing started."""
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.settings = settings
        self.domain_id = free_domain_id() if domain_id is None else domain_id
        self._launches: dict[str, Launch] = {}
        self._expected_exit: set[str] = set()
        self._crashes: list[tuple[str, str]] = []
        self._launch_log: IO[str] = open(self.directory / 'launch.log', 'a', encoding='utf-8')
        self.kills: list[tuple[str, float, int]] = []
        #: The environment the nodes get (domain, discovery range, Fast DDS profile): for other clients.
        self.env: dict[str, str] = Launch([], domain_id=self.domain_id, handle_signals=False).env
        self.starts: dict[str, list[float]] = {name: [] for name in NODE_NAMES}

    # -- the nodes ------------------------------------------------------------------------------------
    def node(self, name: str) -> Node:
        """The launch description of node ``name``."""
        s = self.settings
        output = f'file:{self.directory / (name + ".log")}'
        extra = [_p(k, v) for k, v in s.overrides.get(name, {}).items()]
        args = [a for pair in extra for a in pair]
        if name == 'hardware':
            node = hardware_node(sim_time=s.sim_time, quiet=True, thread_priority=s.thread_priority)
            if s.sim_time:
                args = ['-p', 'real_time_factor:=1.0', *args]
        elif name == 'tracker':
            node = tracker_node(sim_time=s.sim_time, quiet=True, thread_priority=s.thread_priority)
        elif name == 'controller':
            # a restarted controller goes on from the ASC's saved state (as sim_closed_loop.py --respawn)
            node = controller_node(controller=s.controller, sim_time=s.sim_time, quiet=True,
                                   thread_priority=s.thread_priority,
                                   state_file=self.directory / 'controller_state.pkl')
            args = [*_p('enabled', s.enabled), *args]
        elif name == 'disturbance':
            node = disturbance_node(extra_params=[resolve_preset(s.preset, 'disturbance')],
                                    sim_time=s.sim_time, quiet=True, thread_priority=s.thread_priority)
        else:
            raise FaultGraphError(f'node: one of {NODE_NAMES} expected, got {name!r}')
        return replace(node, output=output, required=False,
                       ros_arguments=(*node.ros_arguments, *args))

    def start(self, names: tuple[str, ...] = NODE_NAMES) -> None:
        """Start the nodes ``names`` (each not running now).

        Raises:
            FaultGraphError: a node could not be started (the others started here are stopped).
        """
        started = []
        try:
            for name in names:
                self.start_node(name)
                started.append(name)
        except FaultGraphError:
            for name in started:
                self.stop_node(name)
            raise

    def start_node(self, name: str) -> float:
        """Start node ``name`` (again); the wall time it was started.

        Raises:
            FaultGraphError: it runs already, or the launch refused.
        """
        if self.alive(name):
            raise FaultGraphError(f'{name}: already running')
        launch = Launch([self.node(name)], domain_id=self.domain_id, stdout=self._launch_log,
                        handle_signals=False, sigint_timeout_s=5.0, sigterm_timeout_s=3.0)
        try:
            launch.start()
        except LaunchError as exc:
            raise FaultGraphError(f'{name}: {exc}') from exc
        self._launches[name] = launch
        self._expected_exit.discard(name)
        t = time.time()
        self.starts[name].append(t)
        return t

    def pid(self, name: str) -> int | None:
        """The process id of node ``name`` while it runs."""
        launch = self._launches.get(name)
        if launch is None:
            return None
        proc = launch.processes().get(name)
        return proc.pid if proc is not None and proc.poll() is None else None

    def alive(self, name: str) -> bool:
        """True while node ``name``'s process runs."""
        return self.pid(name) is not None

    def kill(self, name: str, sig: int = signal.SIGKILL) -> float:
        """Send ``sig`` to node ``name``; the wall time it was sent.

        Raises:
            FaultGraphError: the node does not run.
        """
        pid = self.pid(name)
        if pid is None:
            raise FaultGraphError(f'{name}: not running, cannot signal it')
        self._expected_exit.add(name)
        t = time.time()
        os.kill(pid, sig)
        self.kills.append((name, t, int(sig)))
        return t

    def wait_exit(self, name: str, timeout_s: float = 10.0) -> int | None:
        """Wait for node ``name``'s launch to end; its exit code (None: still running)."""
        launch = self._launches.get(name)
        if launch is None:
            return 0
        code = launch.wait(timeout_s)
        if code is not None:
            launch.shutdown()
        return code

    def stop_node(self, name: str) -> None:
        """Stop node ``name`` cleanly (SIGINT, then escalation) if it runs."""
        launch = self._launches.pop(name, None)
        if launch is not None:
            self._expected_exit.add(name)
            launch.shutdown()

    def crashes(self) -> list[tuple[str, str]]:
        """``(node, why)`` of every node that exited without being signalled here (checked now)."""
        for name, launch in list(self._launches.items()):
            if name in self._expected_exit:
                continue
            code = launch.wait(0)
            if code is not None:
                self._crashes.append((name, launch.reason or f'exited with code {code}'))
                self._expected_exit.add(name)
        return list(self._crashes)

    def log_text(self, name: str) -> str:
        """What node ``name`` wrote so far (all its runs)."""
        try:
            return (self.directory / f'{name}.log').read_text(encoding='utf-8', errors='replace')
        except OSError:
            return ''

    def stop(self) -> None:
        """Stop every node (the disturbance first, the hardware last) and close the launch log."""
        for name in reversed(NODE_NAMES):
            self.stop_node(name)
        self._launch_log.close()

    def __enter__(self) -> FaultGraph:
        """Start every node."""
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop every node."""
        self.stop()
