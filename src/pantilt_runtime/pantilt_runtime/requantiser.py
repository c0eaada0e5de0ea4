"""First-order error-feedback (sigma-delta) requantiser of a torque onto a converter's grid, ROS-free.

One law, two places that need it: the ASC's D/A modulator (``pantilt_control.dac_modulator``, in the
controller, onto the paper's 12-bit D/A) and the hardware node's torque dither (``pantilt_hw.torque_dither``,
where each write to the amplifiers or servos happens, onto their grid: a Dynamixel's Goal Current codes).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ['ErrorFeedbackRequantiser', 'RequantiserError']


class RequantiserError(ValueError):
    """An invalid grid ("field: reason")."""


class ErrorFeedbackRequantiser:
    """Time-weighted first-order error-feedback (sigma-delta) requantiser onto a grid of codes.

    The requantiser integrates the torque error actually held, e ← e + (u_wanted − output)·Δt, and picks
    the code nearest to u + e/h for the next hold of expected length h. The codes then average to u and the
    quantisation error has the spectrum of a first difference (zero at DC): with calls at 100 Hz the error
    left below 1 Hz is negligible, where plain rounding leaves a correlated error of up to half a code.
    Calls at the same instant hold nothing between them, so their order does not matter.

    Args:
        lsb: torque per code per axis, N·m (> 0).
        code_min: lowest code per axis (≤ 0).
        code_max: highest code per axis (≥ 0).
    """

    def __init__(self, lsb: ArrayLike, code_min: ArrayLike, code_max: ArrayLike) -> None:
        """Set up the grid."""
        self.lsb = np.asarray(lsb, dtype=float).copy()
        self._code_min = np.asarray(code_min, dtype=float) + np.zeros_like(self.lsb)
        self._code_max = np.asarray(code_max, dtype=float) + np.zeros_like(self.lsb)
        if self.lsb.ndim != 1 or not (np.isfinite(self.lsb).all() and (self.lsb > 0.0).all()):
            raise RequantiserError(f'lsb: finite positive torques per code expected, got {lsb!r}')
        if not ((self._code_min <= 0.0).all() and (self._code_max >= 0.0).all()):
            raise RequantiserError(f'code_min, code_max: a range around code 0 expected, got '
                                   f'{code_min!r}, {code_max!r}')
        self.reset()

    def reset(self) -> None:
        """Forget the accumulated error and the time."""
        self._error = np.zeros_like(self.lsb)
        self._out = np.zeros_like(self.lsb)
        self._time: float | None = None
        self._periodic_time: float | None = None
        self.hold_s: float | None = None

    def zero(self, axes: ArrayLike) -> None:
        """Output zero on ``axes`` (bool per axis) from now on, with no error left to pay back there."""
        axes = np.asarray(axes, dtype=bool)
        self._error = np.where(axes, 0.0, self._error)
        self._out = np.where(axes, 0.0, self._out)

    def add_error(self, impulse: ArrayLike) -> None:
        """Add ``impulse`` (N·m·s per axis) to the error to pay back: torque held that ``step`` did not see.

        For an output that took effect later than the ``now`` of its step: the output before it was held
        that much longer (:meth:`pantilt_hw.torque_dither.TorqueDither.written`).
        """
        self._error = self._error + np.asarray(impulse, dtype=float)

    @property
    def periodic_time(self) -> float | None:
        """Time of the last periodic call, s (None before the first)."""
        return self._periodic_time

    @property
    def lowest(self) -> np.ndarray:
        """The lowest output per axis, N·m."""
        return self._code_min * self.lsb

    @property
    def highest(self) -> np.ndarray:
        """The highest output per axis, N·m."""
        return self._code_max * self.lsb

    def quantise(self, u: ArrayLike) -> np.ndarray:
        """The code nearest to ``u`` (N·m), as a torque (N·m)."""
        codes = np.minimum(np.maximum(np.round(np.asarray(u, dtype=float) / self.lsb), self._code_min),
                           self._code_max)
        return codes * self.lsb

    def step(self, now: float, held_wanted: ArrayLike, next_wanted: ArrayLike, periodic: bool) -> np.ndarray:
        """Account for the output held since the last call and choose the next one.

        Args:
            now: current time, s (clamped to be non-decreasing).
            held_wanted: the torque wanted while the previous output was held, N·m.
            next_wanted: the torque wanted from now on, N·m.
            periodic: a periodic call (the joint-state cycle: its intervals set the expected hold h).

        Returns:
            The torque to output now, N·m, on the grid.
        """
        if periodic:
            if self._periodic_time is not None and now > self._periodic_time:
                interval = now - self._periodic_time
                previous = interval if self.hold_s is None else self.hold_s
                self.hold_s = previous + 0.1 * (interval - previous)
            self._periodic_time = now
        if self._time is not None:
            dt = max(0.0, now - self._time)
            self._error = self._error + (np.asarray(held_wanted, dtype=float) - self._out) * dt
        self._time = now if self._time is None else max(self._time, now)
        hold = self.hold_s if self.hold_s else 0.01
        wanted = np.asarray(next_wanted, dtype=float) + self._error / hold
        out = self.quantise(wanted)
        # In saturation the error cannot be paid back: drop it rather than wind up.
        inside = (wanted > self.lowest) & (wanted < self.highest)
        self._error = np.where(inside, self._error, 0.0)
        self._out = out
        return out.copy()
