"""The driver interface: what the hardware node needs from any pan/tilt backend.

A real rig has two motor amplifiers behind a D/A converter and two RVDTs behind an A/D converter. The
interface keeps what such hardware needs honest:

- ``open``/``close`` acquire and release the device; ``enable``/``disable`` switch the amplifiers (power
  stage) on and off. A driver never outputs torque while disabled: ``disable`` writes zero first and
  ``write_torque`` on a disabled driver raises.
- ``read_state`` returns the latest sample with the instant it was taken (``stamp_s``, on the driver's
  clock: the sim's time, or the wall clock for real hardware), not the instant it was read.
- A fault (amplifier trip, lost encoder, communication loss) latches: the driver disables itself and
  reports the reason in ``fault`` until ``clear_fault``. ``recover`` tries to bring a faulted device back
  (the hardware node calls it about once a second while the driver is faulted); the power stage stays off
  until ``enable``.
- ``diagnostics`` gives key/values the node adds to its ``/diagnostics`` status.
- ``torque_grid`` says which torques the amplifiers can output (whole current or D/A codes), so that the
  drive loop can dither its writes onto it (``pantilt_hw.torque_dither``); None when continuous or not
  known yet.

Every method but ``diagnostics`` (and the ``state``/``fault`` properties) is called from one thread only:
the thread that opened the driver (the hardware node's drive loop).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from enum import IntEnum
from types import TracebackType

import numpy as np
from numpy.typing import ArrayLike

from pantilt_hw.torque_dither import TorqueGrid


class DriverError(RuntimeError):
    """A driver operation that is impossible in the driver's state, or a device failure."""


class DriverState(IntEnum):
    """Where a driver is in its life."""

    CLOSED = 0
    OPEN = 1        # device acquired, power stage off
    ENABLED = 2     # power stage on
    FAULT = 3       # latched fault, power stage off


@dataclass(frozen=True)
class JointSample:
    """One sample of both joints [pan, tilt].

    Attributes:
        stamp_s: the instant the sample was taken, s (driver clock).
        position: RVDT angle, rad (pan relative to the base, tilt relative to the pan table).
        velocity: joint rate, rad/s.
        effort: torque applied by the motors, N·m.
    """

    stamp_s: float
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class PanTiltDriver(abc.ABC):
    """A pan/tilt backend. Subclasses implement the ``_do_*`` hooks; this class keeps the state machine."""

    def __init__(self) -> None:
        """Start closed."""
        self._state = DriverState.CLOSED
        self._fault: str | None = None

    # -- state machine --------------------------------------------------------------------------------
    @property
    def state(self) -> DriverState:
        """The driver's state."""
        return self._state

    @property
    def enabled(self) -> bool:
        """True while the power stage is on."""
        return self._state is DriverState.ENABLED

    @property
    def fault(self) -> str | None:
        """The latched fault's reason, None when healthy."""
        return self._fault

    def open(self) -> None:
        """Acquire the device (power stage off).

        Raises:
            DriverError: the device cannot be opened.
        """
        if self._state is not DriverState.CLOSED:
            return
        self._do_open()
        self._state = DriverState.OPEN

    def close(self) -> None:
        """Switch off and release the device (idempotent); released also when switching off fails.

        Raises:
            DriverError: switching off failed (the device is released all the same).
        """
        if self._state is DriverState.CLOSED:
            return
        try:
            if self._state is DriverState.ENABLED:
                self.disable()
        finally:
            self._do_close()
            self._state = DriverState.CLOSED

    def enable(self) -> None:
        """Switch the power stage on (with zero torque).

        Raises:
            DriverError: the driver is closed or faulted.
        """
        if self._state is DriverState.ENABLED:
            return
        if self._state is not DriverState.OPEN:
            raise DriverError(f'enable: driver is {self._state.name.lower()}'
                              + (f' ({self._fault})' if self._fault else ''))
        self._do_write_torque(np.zeros(2))
        self._do_enable()
        self._state = DriverState.ENABLED

    def disable(self) -> None:
        """Write zero torque and switch the power stage off (idempotent)."""
        if self._state is DriverState.ENABLED:
            self._do_write_torque(np.zeros(2))
            self._do_disable()
            self._state = DriverState.OPEN

    def set_fault(self, reason: str) -> None:
        """Latch a fault: zero torque, power stage off (latched also when switching off fails).

        Raises:
            DriverError: switching off failed (the fault is latched all the same).
        """
        try:
            if self._state is DriverState.ENABLED:
                self._do_write_torque(np.zeros(2))
                self._do_disable()
        finally:
            if self._state is not DriverState.CLOSED:
                self._state = DriverState.FAULT
            self._fault = reason

    def clear_fault(self) -> None:
        """Clear a latched fault (the power stage stays off until ``enable``)."""
        if self._state is DriverState.FAULT:
            self._state = DriverState.OPEN
        self._fault = None

    def write_torque(self, torque: ArrayLike) -> None:
        """Command the motor torque [pan, tilt], N·m (already validated and limited by the safety layer).

        Raises:
            DriverError: the power stage is off.
        """
        if self._state is not DriverState.ENABLED:
            raise DriverError(f'write_torque: driver is {self._state.name.lower()}, not enabled')
        self._do_write_torque(np.asarray(torque, dtype=float))

    def read_state(self) -> JointSample:
        """The latest joint sample (works while open, enabled or faulted).

        Raises:
            DriverError: the driver is closed.
        """
        if self._state is DriverState.CLOSED:
            raise DriverError('read_state: driver is closed')
        return self._do_read_state()

    def recover(self) -> bool:
        """Try to bring a faulted device back (called about once a second while the driver is faulted).

        A backend that can (reopen a lost port, clear a latched error) overrides this: on success the
        device is open with the power stage off and the fault cleared (``clear_fault``), so that only a new
        ``enable`` drives it again. The default cannot recover anything.

        Returns:
            True when the driver is OPEN again with the power stage off, False while it is not.
        """
        return False

    @property
    def torque_grid(self) -> TorqueGrid | None:
        """The torques the amplifiers can output, N·m per code (None: continuous, or unknown while closed)."""
        return None

    def diagnostics(self) -> dict[str, str]:
        """Key/values the hardware node adds to its ``/diagnostics`` status (default: none).

        Called from the node's executor thread, not the driver's own: it must not touch the device, only
        read what the driver keeps.
        """
        return {}

    def __enter__(self) -> PanTiltDriver:
        """Open the driver."""
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Close the driver (zero torque first)."""
        self.close()

    # -- hooks ----------------------------------------------------------------------------------------
    @abc.abstractmethod
    def _do_open(self) -> None:
        """Acquire the device."""

    @abc.abstractmethod
    def _do_close(self) -> None:
        """Release the device."""

    @abc.abstractmethod
    def _do_enable(self) -> None:
        """Power stage on."""

    @abc.abstractmethod
    def _do_disable(self) -> None:
        """Power stage off."""

    @abc.abstractmethod
    def _do_write_torque(self, torque: np.ndarray) -> None:
        """Send a torque [pan, tilt] (N·m) to the amplifiers."""

    @abc.abstractmethod
    def _do_read_state(self) -> JointSample:
        """Read the latest sample."""
