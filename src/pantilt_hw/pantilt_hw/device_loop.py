"""The thread that owns a real device's driver (every backend but the simulator), ROS-free.

A serial bus's SDK has no lock of its own (``dynamixel_sdk``'s ``is_using`` flag is no lock), so exactly
one thread ever calls the driver: this loop's. It opens the driver, cycles at the joint-state rate on the
wall clock and closes it; the node's lifecycle callbacks (the executor thread) post their requests to it
(``start`` → open, ``enable``, ``disable``, ``stop`` → close) and wait for the outcome, bounded, with the
reason on failure. A request that times out is cancelled, or undone when it was already under way (an
enable that completes late is disabled again), so a failed activate never leaves the motors on.

Every cycle: ``read_state()`` → the sample out (stamp = the sample's ``stamp_s``, the driver's wall clock) →
``safety.output(now, position)`` (torque and travel limits, command watchdog) → ``write_torque`` while
active. A command that arrives between two cycles is also written at once (the safety layer's output for
the last sample's position), not a cycle later: a controller in another process answers each sample a
millisecond or two after it goes out, and holding its answer to the next cycle would add a whole period
(5 ms at 200 Hz) to the loop's delay (``commands_written_at_once`` counts these writes). With
``torque_dither`` each write's code is chosen at ``now`` and tells the dither, once written, how much
later it left (``TorqueDither.written``): the servos held the code before meanwhile. How late the cycles
start and how long writes take to leave (median / p99 / max over the last ``TIMING_WINDOW``) are on
``/diagnostics`` (``cycle_late_ms``, ``write_delay_ms``): the host's share of the torque path's timing.

A ``DriverError``, or a fault the driver latched itself, turns the torque off (the driver's
``set_fault``) and stops the writing; the loop then leaves the device alone but for ``recover()`` about
once a second (``RECOVER_PERIOD_S``). Once that brings it back (OPEN, torque off) samples flow again, but
the motors are driven only after a new ``enable`` (a lifecycle deactivate → activate), which fails with
the fault's reason while the fault persists.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from pantilt_hw.drive_loop import DriveLoop, Log, LoopOutputs, stamp_ns
from pantilt_hw.drivers.base import DriverError, DriverState, PanTiltDriver
from pantilt_hw.safety import SafetyLayer, WatchdogEvent

__all__ = ['DeviceLoop']


def _spread_ms(values: deque[float]) -> str:
    """'median / p99 / max' of durations (s) in ms, or 'n/a' before the first."""
    if not values:
        return 'n/a'
    a = np.asarray(list(values)) * 1e3
    return f'{np.median(a):.2f} / {np.percentile(a, 99):.2f} / {a.max():.2f}'


def _reason(exc: Exception) -> str:
    """A driver's failure in words: a DriverError's own message, else the exception's type and message."""
    return str(exc) if isinstance(exc, DriverError) else f'{type(exc).__name__}: {exc}'


class _Request:
    """One lifecycle request to the owner thread, and its outcome."""

    def __init__(self, name: str, action: Callable[[], None], undo: Callable[[], None] | None) -> None:
        self.name = name
        self.action = action
        self.undo = undo
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.started = False
        self.cancelled = False
        self.error: str | None = None


class DeviceLoop(DriveLoop):
    """The owner thread of a real driver (see the module docstring).

    Args:
        driver: the driver (closed; opened by ``start`` on the loop's thread).
        safety: the safety layer.
        rate_hz: cycles (joint-state samples) per second, Hz.
        outputs: where the samples go.
        log: where the loop reports.
        clock: the clock of the watchdog and of the commands' arrival, s (the driver's sample clock).
        request_timeout_s: longest wait for the loop's thread to carry out a request, s.
        running: False once the process is shutting down.
        torque_dither: dither the writes onto the driver's grid (see :class:`DriveLoop`).
        torque_dither_hold_s: the dither's shortest hold of a code, s (see :class:`DriveLoop`).
    """

    #: Period of ``recover()`` calls while the driver is faulted, s.
    RECOVER_PERIOD_S = 1.0
    #: Cycles and writes over which ``cycle_late_ms`` and ``write_delay_ms`` are taken (10 s at 200 Hz).
    TIMING_WINDOW = 2000

    def __init__(self, driver: PanTiltDriver, safety: SafetyLayer, rate_hz: float, outputs: LoopOutputs,
                 log: Log, clock: Callable[[], float] = time.time, request_timeout_s: float = 5.0,
                 running: Callable[[], bool] = lambda: True, torque_dither: bool = False,
                 torque_dither_hold_s: float = 0.0) -> None:
        """Nothing started."""
        super().__init__(driver, safety, log, running, torque_dither=torque_dither,
                         torque_dither_hold_s=torque_dither_hold_s)
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f'rate_hz: a positive rate expected, got {rate_hz!r}')
        self.period_s = 1.0 / rate_hz
        self.outputs = outputs
        self.request_timeout_s = request_timeout_s
        self._clock = clock
        self._cond = threading.Condition()
        self._requests: deque[_Request] = deque()
        self.samples = 0
        self.stale_samples = 0
        self.overruns = 0
        self.faults = 0
        self.recover_attempts = 0
        self.last_fault = ''
        self._recovered_from = ''
        self._last_stamp = math.nan
        self._last_position: Any = None
        self._command_waiting = False
        self.commands_written_at_once = 0
        self._cycle_late: deque[float] = deque(maxlen=self.TIMING_WINDOW)    # s, per cycle
        self._write_delay: deque[float] = deque(maxlen=self.TIMING_WINDOW)   # s, per write
        self._next_recover = math.inf
        self._rate_mark: tuple[float, int] | None = None

    # -- the node's side (executor thread) ----------------------------------------------------------
    def submit(self, data: Any) -> Any:
        """Take a torque command (as ``DriveLoop.submit``) and wake the owner thread to write it now."""
        result = super().submit(data)
        if result[0] is not None and result[0].accepted:
            with self._cond:
                self._command_waiting = True
                self._cond.notify_all()
        return result

    def now(self) -> float:
        """Wall time, s."""
        return self._clock()

    def start(self) -> None:
        """Start the owner thread and open the driver on it.

        Raises:
            DriverError: the device cannot be opened, or the thread did not answer in time (the reason);
                the thread is stopped again.
        """
        self._start_thread('pantilt_driver')
        try:
            self._call('open', self.driver.open, undo=None)
        except DriverError:
            self._call_close_quietly()
            self._end_thread()
            raise

    def enable(self) -> None:
        """Motors on (zero torque until a fresh command), then drive.

        Raises:
            DriverError: the driver is faulted or cannot enable (its reason), or no answer in time.
        """
        self._call('enable', self._enable, undo=self._disable)

    def disable(self) -> None:
        """Stop driving: zero torque, motors off (a failure is logged; the driver latches it as a fault)."""
        try:
            self._call('disable', self._disable, undo=None)
        except DriverError as exc:
            self.log.error(f'disable: {exc}')

    def stop(self) -> None:
        """Zero torque, motors off, close the driver on its thread, then end the thread (idempotent)."""
        with self.lock:
            self.active = False
        self._call_close_quietly()
        self._end_thread()

    def warning(self) -> str | None:
        """After a recovered fault, until a new enable: what happened and that the motors stay off."""
        if self._recovered_from and not self.active:
            return f'recovered from fault ({self._recovered_from}): torque off until a new activate'
        return None

    def diagnostics(self) -> dict[str, Any]:
        """The cycle's counters and measured rate, the driver's state and faults."""
        now = time.monotonic()
        rate = math.nan
        if self._rate_mark is not None and now > self._rate_mark[0]:
            rate = (self.samples - self._rate_mark[1]) / (now - self._rate_mark[0])
        self._rate_mark = (now, self.samples)
        return {
            'driver_state': self.driver.state.name.lower(),
            'joint_state_rate_hz': round(1.0 / self.period_s, 3),
            'joint_state_rate_hz_measured': round(rate, 1), 'joint_states_published': self.samples,
            'stale_samples': self.stale_samples, 'cycle_overruns': self.overruns, 'faults': self.faults,
            'last_fault': self.last_fault or 'none', 'recover_attempts': self.recover_attempts,
            'commands_written_at_once': self.commands_written_at_once,
            'cycle_late_ms': _spread_ms(self._cycle_late), 'write_delay_ms': _spread_ms(self._write_delay),
            **self.dither_diagnostics()}

    def _call(self, name: str, action: Callable[[], None], undo: Callable[[], None] | None) -> None:
        thread = self._thread
        if thread is None or not thread.is_alive():
            raise DriverError(f'{name}: the driver thread is not running' + (f' ({self.error})' if self.error
                                                                              else ''))
        request = _Request(name, action, undo)
        with self._cond:
            self._requests.append(request)
            self._cond.notify_all()
        if not request.done.wait(self.request_timeout_s):
            with request.lock:
                if not request.done.is_set():
                    request.cancelled = True
            if request.cancelled:
                late = ' (undone when it completes)' if request.started and undo else ''
                raise DriverError(f'{name}: no answer from the driver thread within '
                                  f'{self.request_timeout_s} s{late}')
        if request.error is not None:
            raise DriverError(request.error)

    def _call_close_quietly(self) -> None:
        thread = self._thread
        if thread is None or not thread.is_alive():
            return
        try:
            self._call('close', self._close, undo=None)
        except DriverError as exc:
            self.log.error(f'close: {exc}')

    def _end_thread(self) -> None:
        with self._cond:
            self._stop.set()
            self._cond.notify_all()
        self._join()

    # -- the owner thread ---------------------------------------------------------------------------
    def _enable(self) -> None:
        with self.lock:
            self.safety.reset()
        self.driver.enable()
        with self.lock:
            self._start_dither()
            self.active = True
        self._recovered_from = ''

    def _disable(self) -> None:
        with self.lock:
            self.active = False
            self.safety.reset()
        try:
            self.driver.disable()
        except Exception as exc:               # the power stage may still be on: latch it off
            self._fault(f'disable failed: {_reason(exc)}')
            raise

    def _close(self) -> None:
        with self.lock:
            self.active = False
        self.driver.close()

    def _serve(self) -> None:
        while True:
            with self._cond:
                if not self._requests:
                    return
                request = self._requests.popleft()
            with request.lock:
                if request.cancelled:
                    continue
                request.started = True
            try:
                request.action()
            except Exception as exc:             # a driver's bug is its failure too: the node stays up
                request.error = _reason(exc) or f'{request.name} failed'
            with request.lock:
                late = request.cancelled
                request.done.set()
            if late and request.undo is not None and request.error is None:
                self.log.warning(f'{request.name}: completed after its caller gave up: undone')
                try:
                    request.undo()
                except Exception as exc:
                    self._fault(f'{request.name} undone: {_reason(exc)}')

    def _run(self) -> None:
        next_cycle = time.monotonic()
        while True:
            self._serve()
            if self._stop.is_set():
                return
            now = time.monotonic()
            if now >= next_cycle:
                self._cycle_late.append(now - next_cycle)
                self._cycle()
                next_cycle += self.period_s
                if next_cycle < now:                 # more than a period behind: skip, do not burst
                    next_cycle = now + self.period_s
                    self.overruns += 1
            elif self._command_waiting:
                self._write_waiting_command()
            if self.driver.state is DriverState.FAULT and now >= self._next_recover:
                self._recover()
            with self._cond:
                if not self._requests and not self._stop.is_set() and not self._command_waiting:
                    self._cond.wait(max(0.0, min(next_cycle, self._next_recover) - time.monotonic()))

    def _write_waiting_command(self) -> None:
        """Write the command that arrived since the cycle, for the last sample's position."""
        with self._cond:
            self._command_waiting = False
        driver = self.driver
        if self._last_position is None or driver.state is not DriverState.ENABLED:
            return
        with self.lock:
            if not self.active:
                return
            now = self._clock()
            torque, _ = self.safety.output(now, self._last_position)
            torque = self._dithered(now, torque, periodic=False)
        try:
            driver.write_torque(torque)
        except Exception as exc:
            self._fault(_reason(exc))
            return
        self._wrote(now)
        self.commands_written_at_once += 1
        if driver.state is DriverState.FAULT:
            self._fault(driver.fault or 'fault latched by the driver')

    def _cycle(self) -> None:
        with self._cond:
            self._command_waiting = False      # this cycle writes the latest command anyway
        driver = self.driver
        if driver.state not in (DriverState.OPEN, DriverState.ENABLED):
            return                                   # closed, or faulted: only recover() touches it
        try:
            sample = driver.read_state()
        except Exception as exc:
            self._fault(_reason(exc))
            return
        if driver.state is DriverState.FAULT:        # latched by the driver during the read
            self._fault(driver.fault or 'fault latched by the driver')
            return
        if sample.stamp_s != self._last_stamp and math.isfinite(sample.stamp_s):
            self._last_stamp = sample.stamp_s
            self.outputs.joint_state(stamp_ns(0.0, sample.stamp_s), sample)
            self.samples += 1
        else:
            self.stale_samples += 1                  # the driver had no new sample (a failed read)
        self._last_position = sample.position
        with self.lock:
            now = self._clock()
            torque, watchdog = self.safety.output(now, sample.position)
            active = self.active
            if active:
                torque = self._dithered(now, torque, periodic=True)
        if watchdog is WatchdogEvent.TRIPPED:
            self.log.warning(
                f'watchdog: no command for {self.safety.limits.command_timeout_s} s, torque set to zero')
        if not active:
            return
        try:
            driver.write_torque(torque)
        except Exception as exc:
            self._fault(_reason(exc))
            return
        self._wrote(now)
        if driver.state is DriverState.FAULT:
            self._fault(driver.fault or 'fault latched by the driver')

    def _wrote(self, now: float) -> None:
        """A write decided at ``now`` (s) has left: its delay is kept and the dither told (it owes it)."""
        delay = self._clock() - now
        self._write_delay.append(delay)
        self._written(delay)

    def _fault(self, reason: str) -> None:
        """Torque off (the driver's ``set_fault``), stop driving, recover from now on."""
        with self.lock:
            self.active = False
            self.safety.reset()
        driver = self.driver
        if driver.state is not DriverState.FAULT:
            try:
                driver.set_fault(reason)
            except Exception as exc:
                self.log.error(f'fault: setting torque off failed: {_reason(exc)}')
        self.faults += 1
        self.last_fault = driver.fault or reason
        self._recovered_from = ''
        self._next_recover = time.monotonic() + self.RECOVER_PERIOD_S
        self.log.error(f'fault: {self.last_fault}: torque off; recovering the device every '
                       f'{self.RECOVER_PERIOD_S:g} s, driving again only after a new activate')

    def _recover(self) -> None:
        self.recover_attempts += 1
        self._next_recover = time.monotonic() + self.RECOVER_PERIOD_S
        try:
            back = self.driver.recover()
        except Exception as exc:
            self.log.warning(f'recover: {_reason(exc)}')
            return
        if back and self.driver.state is DriverState.OPEN:
            self._next_recover = math.inf
            self._recovered_from = self.last_fault
            self._last_stamp = math.nan
            self.log.info(f'recovered from fault ({self.last_fault}): torque off until a new activate')

    def _on_error(self) -> None:
        """A bug in the loop (not a driver error): torque off and the device released, on this thread."""
        self.log.error(f'driver thread stopped: {self.error}')
        with self.lock:
            self.active = False
        try:
            self.driver.set_fault(f'driver thread stopped: {self.error}')
            self.driver.close()
        except Exception as exc:
            self.log.error(f'driver thread stopped: closing the driver failed: {_reason(exc)}')
        with self._cond:
            for request in self._requests:
                request.error = f'{request.name}: the driver thread stopped ({self.error})'
                request.done.set()
            self._requests.clear()
