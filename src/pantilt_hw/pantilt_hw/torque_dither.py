"""The hardware node's torque dither: commanded torques onto the amplifiers' grid, exact on average, ROS-free.

A servo takes its torque as a whole number of current codes (a Dynamixel X-series: 2.69 mA, 4.8 mN·m on an
XM430-W350), a D/A converter as a whole number of its codes. Rounding each command to the nearest code
leaves a correlated error of up to half a code, and on a light rig that is the whole disturbance: the 2°,
0.5 Hz tone of the paper needs about one code of torque on the emulated Dynamixel pan/tilt. The dither
picks, at each write, the code that the first-order error-feedback requantiser
(:class:`pantilt_runtime.requantiser.ErrorFeedbackRequantiser`) gives, so that the codes written average to
the torque commanded over the time each was held. It runs where the writes happen, in the drive loop, on
the driver's clock: a controller in another process cannot know when its commands reach the bus, and its
own modulator (the ASC's ``dac_bits``) lost 20–30 dB on the live graph for that (docs/hardware.md).

Never beyond the safety layer's torque limit: the highest code is the last one within it. A torque of
exactly zero (the watchdog's safe output, a disabled axis, a controller's "off") is written as zero, with
no error left over to pay back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from pantilt_runtime.requantiser import ErrorFeedbackRequantiser

__all__ = ['MAX_HOLD_S', 'TorqueDither', 'TorqueGrid']

#: The longest shortest-hold of a code that a setting may ask for (``torque_dither_hold_s``), s: 20 holds per
#: 2 s; beyond it the held code is the loop's error (docs/hardware.md, third series: 47.4 dB at 20 ms).
MAX_HOLD_S = 0.1


@dataclass(frozen=True)
class TorqueGrid:
    """The torques an amplifier can output: whole codes times ``lsb_nm`` within [code_min, code_max].

    Attributes:
        lsb_nm: torque per code [pan, tilt], N·m (> 0).
        code_min: lowest code [pan, tilt] (≤ 0).
        code_max: highest code [pan, tilt] (≥ 0).
    """

    lsb_nm: tuple[float, float]
    code_min: tuple[int, int]
    code_max: tuple[int, int]

    def __post_init__(self) -> None:
        """Refuse a grid that is not one."""
        if len(self.lsb_nm) != 2 or not all(math.isfinite(v) and v > 0.0 for v in self.lsb_nm):
            raise ValueError(f'lsb_nm: two finite positive torques per code expected, got {self.lsb_nm!r}')
        if len(self.code_min) != 2 or len(self.code_max) != 2 or any(
                lo > 0 or hi < 0 for lo, hi in zip(self.code_min, self.code_max)):
            raise ValueError(f'code_min, code_max: ranges around code 0 expected, got '
                             f'{self.code_min!r}, {self.code_max!r}')


class TorqueDither:
    """The requantiser on an amplifier's grid, fed the drive loop's writes (see the module docstring).

    Each change of code costs, on a real bus, the jitter of its way to the servo (the time the host thinks it
    was written against the time it acts: USB latency, the emulator's scheduling) times one code. With
    ``min_hold_s`` the code changes at most that often (the torque wanted meanwhile still counts, averaged
    over the hold), so fewer changes carry that error; the requantiser's error is paid back over the
    longer holds.

    Args:
        grid: the amplifiers' grid.
        torque_limit: the safety layer's torque limit [pan, tilt], N·m: no code beyond it is written.
        min_hold_s: shortest time between two changes of code, s (0: a change at any write).
    """

    def __init__(self, grid: TorqueGrid, torque_limit: ArrayLike, min_hold_s: float = 0.0) -> None:
        """Set up the requantiser for the grid within the limit."""
        if not (math.isfinite(min_hold_s) and 0.0 <= min_hold_s <= MAX_HOLD_S):
            raise ValueError(f'min_hold_s: a duration in [0, {MAX_HOLD_S:g}] s expected, got {min_hold_s!r}')
        self.grid = grid
        self.min_hold_s = min_hold_s
        self._requantiser = self._build(torque_limit)
        self._reset_hold()

    def _reset_hold(self) -> None:
        self._wanted = np.zeros(2)
        self._out = np.zeros(2)
        self._before = np.zeros(2)               # the output before the last write's, N·m
        self._off = np.ones(2, dtype=bool)       # the last write's axes wanted exactly zero
        self._step_time: float | None = None     # the requantiser's last step, s
        self._last_time: float | None = None     # the last write, s
        self._area = np.zeros(2)                 # ∫ wanted dt since the requantiser's last step, N·m·s

    def _build(self, torque_limit: ArrayLike) -> ErrorFeedbackRequantiser:
        lsb = np.asarray(self.grid.lsb_nm, dtype=float)
        within = np.floor(np.asarray(torque_limit, dtype=float) / lsb + 1e-9)
        return ErrorFeedbackRequantiser(lsb, np.maximum(self.grid.code_min, -within),
                                        np.minimum(self.grid.code_max, within))

    def set_limit(self, torque_limit: ArrayLike) -> None:
        """A new torque limit [pan, tilt] (N·m): the grid is cut to it, the accumulated error dropped."""
        self._requantiser = self._build(torque_limit)
        self._reset_hold()

    def reset(self) -> None:
        """Forget the accumulated error (at enable, disable and fault: the motors start from zero)."""
        self._requantiser.reset()
        self._reset_hold()

    def output(self, now: float, wanted: ArrayLike, periodic: bool) -> np.ndarray:
        """The torque to write now (N·m, on the grid) for the torque wanted from now on (N·m).

        Args:
            now: the instant of the write, s (the drive loop's clock).
            wanted: the safety layer's torque [pan, tilt], N·m.
            periodic: the joint-state cycle's write (its intervals set the expected hold), not a write
                between two cycles.
        """
        wanted = np.asarray(wanted, dtype=float)
        self._before = self._out.copy()
        if self._last_time is not None:
            self._area = self._area + self._wanted * max(0.0, now - self._last_time)
        self._last_time = now if self._last_time is None else max(self._last_time, now)
        self._wanted = wanted.copy()
        off = wanted == 0.0
        self._off = off
        step = self._step_time
        due = step is None or now - step >= self.min_hold_s - 1e-9
        if due:
            held = self._area / (now - step) if step is not None and now > step else wanted
            # with a hold, the requantiser's steps are its periods (their intervals set its expected hold)
            out = self._requantiser.step(now, held, wanted, periodic if self.min_hold_s == 0.0 else due)
            self._step_time = now
            self._area = np.zeros(2)
            self._out = out
        out = self._out
        if off.any():
            self._requantiser.zero(off)
            out = np.where(off, 0.0, out)
            self._out = out
        return out.copy()

    def written(self, delay_s: float) -> None:
        """The last :meth:`output` reached the bus ``delay_s`` (s) after its ``now``: account for it.

        Between the instant a write is decided and the instant its bytes leave (the packet built, the
        thread preempted or waiting for the GIL: on the HIL graph 0.3 ms median, 1–2 ms at p90, up to 15 ms;
        docs/hardware.md) the servos still hold the code before, which the requantiser counted as the new
        one: (new − before)·delay is owed and paid back by the next writes; an axis wanted exactly zero
        owes nothing.
        """
        if not (math.isfinite(delay_s) and delay_s > 0.0):
            return
        owed = np.where(self._off, 0.0, (self._out - self._before) * delay_s)
        self._requantiser.add_error(owed)
