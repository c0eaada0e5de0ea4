"""The launcher: start node processes, prefix their output, supervise, shut down without leftovers."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO, Any

from pantilt_tools.launch.environment import clean_shared_memory, free_domain_id, launch_environment
from pantilt_tools.launch.errors import LaunchError
from pantilt_tools.launch.node import Node, parameters_yaml
from pantilt_tools.launch.resolve import resolve_executable

_POLL_S = 0.02
_SETPRIV = shutil.which('setpriv')


def _describe(returncode: int) -> str:
    """Human wording of a Popen return code."""
    if returncode < 0:
        try:
            return f'killed by {signal.Signals(-returncode).name}'
        except ValueError:
            return f'killed by signal {-returncode}'
    return f'exited with code {returncode}'


def exit_status(returncode: int) -> int:
    """Map a Popen return code to a shell exit status (a death by signal N gives 128 + N)."""
    return 128 - returncode if returncode < 0 else returncode


@dataclass
class _Child:
    """Run-time state of one node of the launch."""

    node: Node
    command: list[str]
    env: dict[str, str]
    process: subprocess.Popen | None = None
    reader: threading.Thread | None = None
    log_file: IO[bytes] | None = None
    restart_at: float | None = None
    exited: bool = False
    starts: int = 0


class Launch:
    """A set of node processes started, supervised and stopped together (a context manager).

    Args:
        nodes: The nodes; their labels (name, else executable) must be unique.
        domain_id: ``ROS_DOMAIN_ID`` for every node (None: inherited, unless ``isolated_domain``).
        isolated_domain: Pick a random domain id that no participant on this host uses now.
        discovery_range: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` for every node (None: inherited).
        sigint_timeout_s: At shutdown, wait this long after SIGINT before SIGTERM, s.
        sigterm_timeout_s: Then wait this long after SIGTERM before SIGKILL, s.
        stdout: Where prefixed output lines and the launcher's own ``[launch]`` lines go
            (default: ``sys.stdout`` as it is at the time of each write).
        handle_signals: While running, SIGINT/SIGTERM to this process start the shutdown (a second
            one skips to the next escalation step). Only when ``start()`` runs in the main thread.

    Raises:
        LaunchError: On duplicate labels, both ``domain_id`` and ``isolated_domain``, or a bad
            environment setting.
    """

    def __init__(
        self,
        nodes: Iterable[Node],
        *,
        domain_id: int | None = None,
        isolated_domain: bool = False,
        discovery_range: str | None = 'LOCALHOST',
        sigint_timeout_s: float = 5.0,
        sigterm_timeout_s: float = 5.0,
        stdout: IO[str] | None = None,
        handle_signals: bool = True,
    ) -> None:
        self._nodes = list(nodes)
        labels = [n.label for n in self._nodes]
        duplicates = sorted({x for x in labels if labels.count(x) > 1})
        if duplicates:
            raise LaunchError(f'duplicate node names: {", ".join(duplicates)}')
        if domain_id is not None and isolated_domain:
            raise LaunchError('domain_id and isolated_domain: give one, not both')
        if not (sigint_timeout_s >= 0 and sigterm_timeout_s >= 0):
            raise LaunchError('sigint_timeout_s and sigterm_timeout_s: must be >= 0')
        if isolated_domain:
            domain_id = free_domain_id()
        self.env: dict[str, str] = launch_environment(domain_id=domain_id, discovery_range=discovery_range)
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self._stdout = stdout
        self._handle_signals = handle_signals
        self._out_lock = threading.RLock()
        self._state_lock = threading.Lock()
        self._children: list[_Child] = []
        self._stop = threading.Event()
        self._escalate = threading.Event()
        self._finished = threading.Event()
        self._started = threading.Event()
        self._start_error: BaseException | None = None
        self._monitor: threading.Thread | None = None
        self._tmpdir: tempfile.TemporaryDirectory | None = None
        self._exit_code = 0
        self._reason = ''
        self._killed = False
        self._signals_received = 0
        self._previous_handlers: dict[int, Any] = {}
        self._shut_down = False

    # ------------------------------------------------------------------ public API
    @property
    def domain_id(self) -> int | None:
        """The ``ROS_DOMAIN_ID`` the nodes get (None: unset, DDS default 0)."""
        value = self.env.get('ROS_DOMAIN_ID')
        return int(value) if value else None

    @property
    def reason(self) -> str:
        """Why the launch ended (empty while running)."""
        return self._reason

    def start(self) -> None:
        """Resolve every executable, write parameter dicts out, start every node.

        Raises:
            LaunchError: If an executable cannot be resolved or a process cannot be started (no
                node is left running then), or if the launch was already started.
        """
        if self._monitor is not None:
            raise LaunchError('launch already started')
        self._tmpdir = tempfile.TemporaryDirectory(prefix='pantilt-launch-')
        try:
            self._children = [self._prepare(node, Path(self._tmpdir.name)) for node in self._nodes]
        except Exception:
            self._tmpdir.cleanup()
            raise
        if self._handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous_handlers[sig] = signal.signal(sig, self._on_signal)
        # Processes are started from the monitor thread: the kernel's parent-death signal (setpriv
        # --pdeathsig) follows the thread that forked, and that thread lives until all are stopped.
        self._monitor = threading.Thread(target=self._supervise, name='launch-monitor', daemon=True)
        self._monitor.start()
        self._started.wait()
        if self._start_error is not None:
            self._monitor.join()
            self._restore_signals()
            self._tmpdir.cleanup()
            raise LaunchError(str(self._start_error)) from self._start_error

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait until the launch ends: a required node exited, all nodes exited, or a stop was asked.

        Args:
            timeout: Limit, s (None: no limit).

        Returns:
            The exit code (0, or the status of a required node that failed: its code, or 128 + N
            when signal N killed it), or None if the launch is still running at the timeout.

        Raises:
            LaunchError: If the launch was not started.
        """
        if self._monitor is None:
            raise LaunchError('launch not started')
        if not self._finished.wait(timeout):
            return None
        return self._exit_code

    def shutdown(self) -> int:
        """Stop every node (SIGINT, then SIGTERM, then SIGKILL) and release everything. Idempotent.

        Returns:
            The exit code, as ``wait()`` gives it.
        """
        if self._monitor is not None:
            self._stop.set()
            self._monitor.join()
        if not self._shut_down:
            self._shut_down = True
            self._restore_signals()
            if self._tmpdir is not None:
                self._tmpdir.cleanup()
        return self._exit_code

    def processes(self) -> dict[str, subprocess.Popen]:
        """Return the current process of each started node, by label (after a respawn: the new one)."""
        with self._state_lock:
            return {c.node.label: c.process for c in self._children if c.process is not None}

    def __enter__(self) -> Launch:
        """Start the launch."""
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Shut the launch down."""
        self.shutdown()

    # ------------------------------------------------------------------ internals
    def log(self, message: str) -> None:
        """Write one ``[launch]`` line to the launch's stdout."""
        self._write(f'[launch] {message}\n')

    def _write(self, text: str) -> None:
        with self._out_lock:
            try:
                out = self._stdout if self._stdout is not None else sys.stdout
                out.write(text)
                out.flush()
            except (OSError, ValueError):
                pass

    def _prepare(self, node: Node, tmp: Path) -> _Child:
        exe = resolve_executable(node.package, node.executable)
        files: list[Path] = []
        for i, source in enumerate(node.parameters):
            if isinstance(source, str | Path):
                path = Path(source)
                if not path.is_file():
                    raise LaunchError(f'{node.label}: parameters file not found: {path}')
                files.append(path)
            else:
                path = tmp / f'{node.label}_{i}.yaml'
                path.write_text(parameters_yaml(source))
                files.append(path)
        command = node.command(exe, files)
        if _SETPRIV is not None:
            command = [_SETPRIV, '--pdeathsig', 'TERM', '--', *command]
        env = dict(self.env)
        env.update(node.env or {})
        return _Child(node=node, command=command, env=env)

    def _spawn(self, child: _Child) -> None:
        node = child.node
        if node.output == 'prefix':
            stdout: Any = subprocess.PIPE
        elif node.output == 'quiet':
            stdout = subprocess.DEVNULL
        else:
            path = Path(node.output[len('file:'):])
            path.parent.mkdir(parents=True, exist_ok=True)
            child.log_file = open(path, 'ab')  # closed when the process is reaped
            stdout = child.log_file
        process = subprocess.Popen(
            child.command, env=child.env, stdin=subprocess.DEVNULL, stdout=stdout,
            stderr=subprocess.STDOUT, start_new_session=True)
        with self._state_lock:
            child.process = process
            child.exited = False
            child.restart_at = None
            child.starts += 1
        if process.stdout is not None:
            child.reader = threading.Thread(
                target=self._pump, args=(node.label, process.stdout),
                name=f'launch-out-{node.label}', daemon=True)
            child.reader.start()
        self.log(f'{node.label}: started (pid {process.pid})')

    def _pump(self, label: str, stream: IO[bytes]) -> None:
        with stream:
            for raw in iter(stream.readline, b''):
                line = raw.decode('utf-8', errors='replace').rstrip('\r\n')
                self._write(f'[{label}] {line}\n')

    def _supervise(self) -> None:
        try:
            for child in self._children:
                self._spawn(child)
        except Exception as exc:
            self._start_error = exc
            self._terminate_all()
            self._finish()
            self._started.set()
            return
        self._started.set()
        while not self._stop.is_set():
            now = time.monotonic()
            for child in self._children:
                if child.process is not None and not child.exited and child.process.poll() is not None:
                    self._on_exit(child, now)
                if child.restart_at is not None and now >= child.restart_at and not self._stop.is_set():
                    try:
                        self._spawn(child)
                    except OSError as exc:
                        self.log(f'{child.node.label}: respawn failed: {exc}')
                        child.restart_at = None
            if not self._stop.is_set() and all(c.exited and c.restart_at is None for c in self._children):
                self._reason = self._reason or 'all nodes exited'
                break
            self._stop.wait(_POLL_S)
        if not self._reason:
            self._reason = 'shutdown requested'
        self._terminate_all()
        self._finish()

    def _on_exit(self, child: _Child, now: float) -> None:
        assert child.process is not None
        rc = child.process.returncode
        child.exited = True
        self._reap(child)
        self.log(f'{child.node.label}: {_describe(rc)}')
        if rc == -signal.SIGKILL:
            self._clean_shared_memory()
        if child.node.required:
            self._exit_code = exit_status(rc)
            self._reason = f'required node {child.node.label} {_describe(rc)}'
            self.log(f'{self._reason}: shutting down')
            self._stop.set()
        elif child.node.respawn and not self._stop.is_set():
            child.restart_at = now + child.node.respawn_delay_s
            self.log(f'{child.node.label}: respawning in {child.node.respawn_delay_s:g} s')

    def _reap(self, child: _Child) -> None:
        """After a node's process exited: kill what is left of its process group, close its output."""
        assert child.process is not None
        try:
            os.killpg(child.process.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if child.reader is not None:
            child.reader.join(timeout=1.0)
        if child.log_file is not None:
            child.log_file.close()
            child.log_file = None

    def _alive(self) -> list[_Child]:
        return [c for c in self._children
                if c.process is not None and not c.exited and c.process.poll() is None]

    def _signal_all(self, children: list[_Child], sig: signal.Signals) -> None:
        for child in children:
            assert child.process is not None
            try:
                os.killpg(child.process.pid, sig)
            except (ProcessLookupError, PermissionError):
                pass

    def _wait_exit(self, timeout: float) -> list[_Child]:
        """Wait until every live child exits, the timeout passes, or an escalation is asked."""
        deadline = time.monotonic() + timeout
        while True:
            alive = self._alive()
            if self._escalate.is_set():
                self._escalate.clear()
                return alive
            if not alive or time.monotonic() >= deadline:
                return alive
            time.sleep(_POLL_S)

    def _terminate_all(self) -> None:
        for child in self._children:
            child.restart_at = None
        alive = self._alive()
        steps = ((signal.SIGINT, self.sigint_timeout_s), (signal.SIGTERM, self.sigterm_timeout_s),
                 (signal.SIGKILL, 5.0))
        for sig, timeout in steps:
            if not alive:
                break
            if sig != signal.SIGINT:
                self.log(f'{", ".join(c.node.label for c in alive)}: still running, sending {sig.name}')
            self._signal_all(alive, sig)
            if sig == signal.SIGKILL:
                self._killed = True
            alive = self._wait_exit(timeout)
        for child in self._children:
            if child.process is not None and not child.exited:
                if child.process.poll() is None:
                    child.process.wait()
                child.exited = True
                self._reap(child)
                self.log(f'{child.node.label}: {_describe(child.process.returncode)}')
                if child.process.returncode == -signal.SIGKILL:
                    self._killed = True
        if self._killed:
            self._clean_shared_memory()

    def _clean_shared_memory(self) -> None:
        self._killed = False
        ok = clean_shared_memory()
        self.log('a node was killed: cleaned stale Fast DDS shared-memory files'
                 if ok else 'a node was killed: fastdds shm clean failed or not found')

    def _finish(self) -> None:
        self._finished.set()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self._finished.is_set():
            previous = self._previous_handlers.get(signum)
            if callable(previous):
                previous(signum, frame)
            elif previous in (signal.SIG_DFL, None):
                signal.signal(signum, signal.SIG_DFL)
                os.kill(os.getpid(), signum)
            return
        self._signals_received += 1
        if self._signals_received == 1:
            self.log(f'received {signal.Signals(signum).name}, shutting down')
            self._stop.set()
        else:
            self.log(f'received {signal.Signals(signum).name} again, escalating')
            self._escalate.set()

    def _restore_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for sig, handler in self._previous_handlers.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        self._previous_handlers.clear()
