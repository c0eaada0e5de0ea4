"""What the hardware node drives, whatever the backend: one thread that owns the driver (ROS-free).

A drive loop runs a :class:`~pantilt_hw.drivers.base.PanTiltDriver` on its own thread at the driver's
clock: it hands each joint sample out (:class:`LoopOutputs`), asks the safety layer for the torque at that
instant (``safety.py``: validation, watchdog, torque clip, travel limits — the same for every backend) and
writes it while the loop is *active*, dithered onto the amplifiers' grid when ``torque_dither`` is on
(:mod:`pantilt_hw.torque_dither`: each write is one code of the driver's ``torque_grid``, the codes
averaging to the safety layer's torque over the time each is held). The node only starts and stops it,
switches it on and off (``enable``/``disable``, from the lifecycle callbacks), hands it the commands it
receives (``submit``) and reports its ``diagnostics``. Two loops implement it:

- :class:`pantilt_hw.sim_loop.SimulationLoop` (backend ``sim``): steps the simulated rig from event to
  event and owns time;
- :class:`pantilt_hw.device_loop.DeviceLoop` (a real driver): cycles at the joint-state rate on the wall
  clock; the only thread that ever calls the driver.
"""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable, Sequence
from enum import IntEnum
from typing import Any, Protocol

import numpy as np
from pantilt_runtime.this_thread import name_this_thread

from pantilt_hw.drivers.base import JointSample, PanTiltDriver
from pantilt_hw.safety import CommandCheck, SafetyLayer, SafetyLimits, WatchdogEvent
from pantilt_hw.torque_dither import TorqueDither

__all__ = ['DriveLoop', 'Health', 'Log', 'LoopOutputs', 'stamp_ns']


def stamp_ns(epoch_s: float, t: float) -> int:
    """The stamp (ns) of instant ``t`` (s) of a loop whose time 0 is ``epoch_s`` (s) on the stamps' clock."""
    return round((epoch_s + t) * 1e9)


class Health(IntEnum):
    """A loop's state as ``/diagnostics`` grades it (the values of ``DiagnosticStatus`` levels)."""

    OK = 0
    WARN = 1
    ERROR = 2


class Log(Protocol):
    """Where a loop reports (an rclpy logger, a ``logging.Logger``)."""

    def info(self, message: str) -> Any:
        """An event worth a line."""

    def warning(self, message: str) -> Any:
        """Something went wrong and was handled."""

    def error(self, message: str) -> Any:
        """Something went wrong that stops the motors."""


class LoopOutputs(Protocol):
    """What every loop hands out (the node publishes it)."""

    def joint_state(self, stamp_ns: int, sample: JointSample) -> None:
        """One joint sample, stamped ``stamp_ns`` (ns) on the node's clock."""


class DriveLoop(abc.ABC):
    """The thread that drives a driver; see the module docstring.

    Args:
        driver: the backend's driver (closed; the loop opens it in ``start``).
        safety: the safety layer the torque goes through.
        log: where the loop reports.
        running: False once the process is shutting down (then an exception in the loop is no error).
        torque_dither: dither the writes onto the driver's ``torque_grid`` (from each enable on; a driver
            without a grid is written as before).
        torque_dither_hold_s: the dither's shortest hold of a code, s (``TorqueDither.min_hold_s``).

    Attributes:
        lock: guards ``safety`` and ``active`` (and, for the simulation, the rig) between the node's
            callbacks and the loop's thread.
        active: the loop writes the safety layer's torque (the lifecycle node is active and not faulted).
        error: why the loop's thread stopped unexpectedly (None while it runs or stopped cleanly).
    """

    #: Longest wait for the loop's thread to end on ``stop``, s.
    JOIN_TIMEOUT_S = 5.0

    def __init__(self, driver: PanTiltDriver, safety: SafetyLayer, log: Log,
                 running: Callable[[], bool] = lambda: True, torque_dither: bool = False,
                 torque_dither_hold_s: float = 0.0) -> None:
        """Nothing started."""
        self.torque_dither = torque_dither
        self.torque_dither_hold_s = torque_dither_hold_s
        self._dither: TorqueDither | None = None
        self.driver = driver
        self.safety = safety
        self.log = log
        self.lock = threading.Lock()
        self.active = False
        self.error: str | None = None
        self._running = running
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- what the node calls ------------------------------------------------------------------------
    @property
    def epoch_s(self) -> float:
        """The instant of the loop's time 0 on the node's stamp clock, s."""
        return 0.0

    @abc.abstractmethod
    def now(self) -> float:
        """The loop's current time, s (the clock of the safety layer's watchdog)."""

    @abc.abstractmethod
    def start(self) -> None:
        """Open the driver and start the thread.

        Raises:
            DriverError: the device cannot be opened (the reason); nothing is left running.
        """

    @abc.abstractmethod
    def enable(self) -> None:
        """Switch the motors on (zero torque until a fresh command) and start writing the torque.

        Raises:
            DriverError: the driver cannot be enabled (the reason).
        """

    @abc.abstractmethod
    def disable(self) -> None:
        """Stop writing, zero torque and switch the motors off (state keeps being sampled)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Zero torque, motors off, stop and join the thread, close the driver (idempotent)."""

    def submit(self, data: Sequence[float]) -> tuple[CommandCheck | None, WatchdogEvent]:
        """Take a torque command ``[pan, tilt]`` (N·m) received now.

        Returns:
            The safety layer's check and watchdog event; ``(None, NONE)`` when the loop is not active (the
            command is dropped and counted as ``inactive``).
        """
        with self.lock:
            if not self.active:
                self.safety.counters.dropped.setdefault('inactive', 0)
                self.safety.counters.dropped['inactive'] += 1
                return None, WatchdogEvent.NONE
            return self.safety.submit(data, self.now())

    def apply_live(self, limits: SafetyLimits, driver_config: Any) -> None:
        """Apply new safety limits and the backend configuration's live values at once."""
        with self.lock:
            self.safety.limits = limits
            self.safety.watchdog.timeout_s = limits.command_timeout_s
            if self._dither is not None:
                self._dither.set_limit(limits.torque_limit)
            self._apply_driver_config(driver_config)

    def _apply_driver_config(self, driver_config: Any) -> None:  # noqa: B027 (a hook, optional)
        """Take the backend configuration's live values (under ``lock``); none by default."""

    @property
    def fault(self) -> str | None:
        """Why the motors are off against the node's will: the driver's latched fault or the loop's error."""
        return self.driver.fault or self.error

    def warning(self) -> str | None:
        """A state worth a warning on ``/diagnostics`` (None: nothing to say)."""
        return None

    @abc.abstractmethod
    def diagnostics(self) -> dict[str, Any]:
        """The loop's key/values for ``/diagnostics`` (called about once per diagnostics period)."""

    def dither_diagnostics(self) -> dict[str, Any]:
        """``torque_dither``: off, on (with the grid's torque per code), or requested with no grid to use."""
        dither = self._dither
        if not self.torque_dither:
            return {'torque_dither': 'off'}
        if dither is None:
            return {'torque_dither': 'on, no grid (continuous torque or not enabled yet)'}
        lsb = ', '.join(f'{1e3 * v:.4g}' for v in dither.grid.lsb_nm)
        hold = f', codes held >= {1e3 * dither.min_hold_s:g} ms' if dither.min_hold_s else ''
        return {'torque_dither': f'on, [{lsb}] mN·m per code{hold}'}

    # -- for the loops ------------------------------------------------------------------------------
    def _start_dither(self) -> None:
        """At enable (under ``lock``): a fresh dither on the driver's grid within the torque limit, if on."""
        grid = self.driver.torque_grid if self.torque_dither else None
        self._dither = None if grid is None else TorqueDither(grid, self.safety.limits.torque_limit,
                                                              self.torque_dither_hold_s)

    def _dithered(self, now: float, torque: np.ndarray, periodic: bool) -> np.ndarray:
        """The torque to write at ``now`` (s): the safety layer's ``torque`` itself, or its dithered code."""
        dither = self._dither
        return torque if dither is None else dither.output(now, torque, periodic)

    def _written(self, delay_s: float) -> None:
        """The last dithered write left ``delay_s`` (s) after its ``now`` (``TorqueDither.written``)."""
        with self.lock:
            if self._dither is not None:
                self._dither.written(delay_s)

    def _start_thread(self, name: str) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run_guarded, name=name, daemon=True)
        self._thread.start()

    def _join(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=self.JOIN_TIMEOUT_S)
            if self._thread.is_alive():
                self.log.error(f'{self._thread.name}: thread did not stop within {self.JOIN_TIMEOUT_S} s')
            self._thread = None

    def _run_guarded(self) -> None:
        name_this_thread()
        try:
            self._run()
        except Exception as exc:  # reported on /diagnostics, the motors are switched off
            if self._stop.is_set() or not self._running():
                return                # shutting down (SIGINT/SIGTERM): the context went first
            self.error = f'{type(exc).__name__}: {exc}'
            self._on_error()

    @abc.abstractmethod
    def _run(self) -> None:
        """The thread's body: until ``_stop`` is set."""

    @abc.abstractmethod
    def _on_error(self) -> None:
        """The thread stopped on an unexpected exception (``error`` is set): report it, motors off."""
