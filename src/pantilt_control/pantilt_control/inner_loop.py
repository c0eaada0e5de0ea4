"""Inner position loop on the RVDT joint angles, the servo the feedback AVC drives (section 3.3).

The paper's AVC "needs two additional sensors of RVDT for inner loop servo motor position control using a
simple proportional controller, since the plant model to be identified should be stable". With the joint
dynamics of eq. 1, ``q'' = m·τ − b·q'`` (b ≈ 0.5 1/s of viscous friction), a proportional loop
``τ = K_p (r − q)/m`` has closed-loop damping ζ = b/(2√K_p): 0.05 for a 1 Hz loop, and sampled at 100 Hz
behind a 10 ms motor lag it is unstable (docs/avc.md gives the numbers). So the loop here is PD on the RVDT
angle and rate, designed in acceleration units and divided by the nominal m so that its bandwidth does not
depend on the (very different) inertias of the two axes:

    α_cmd = K_p·(r − q) − K_d·q',   clipped to ±accel_limit,     τ = M̂⁻¹·α_cmd,

with M̂ = [[m_1, c_u·m_2], [c_u·m_1, m_2]] the nominal acceleration matrix of the rig (pantilt_hw.plant;
c_u the belts' cross-coupling, ``coupling_nominal``; 0 gives the plain per-axis τ_k = α_k/m_k).

It runs at every joint-state sample; the AVC sets the reference r (the joint angle it wants) once per
vision frame, and the loop ramps to it over one frame period (first-order hold, ``interpolation='linear'``):
a staircase reference would leave a ripple at the frame rate in the camera angle between frames, which the
camera never sees and the AVC cannot cancel (docs/avc.md). :meth:`InnerPositionLoop.hold` is the safe
mode: r := the last measured joint angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

N_AXES = 2
INTERPOLATIONS = ('linear', 'hold')


class InnerLoopError(ValueError):
    """An invalid inner-loop parameter or input."""


@dataclass(frozen=True)
class InnerLoopParameters:
    """Gains of the PD joint-angle loop.

    Attributes:
        kp: proportional gain K_p, (rad/s²)/rad = 1/s² (ω_n² of the loop); default (2π·3.2 Hz)².
        kd: rate gain K_d, (rad/s²)/(rad/s) = 1/s; with the friction b the damping is (K_d + b)/(2√K_p).
        m_nominal: nominal 1/inertia per axis [pan, tilt], rad/s² per N·m (divides the acceleration).
        coupling_nominal: nominal actuator cross-coupling c_u, 1 (decoupled through M̂⁻¹; 0 = none).
        accel_limit: clip of the commanded acceleration, rad/s² (the rig's D/A full scale is 20).
        reference_limit_rad: clip of the joint-angle reference, rad.
        interpolation: 'linear' ramps to each new reference over one frame period (the interval between
            the last two references; a step when that is under 1.5 joint-state periods), 'hold' steps to
            it (zero-order hold).
    """

    kp: float = 400.0
    kd: float = 28.0
    m_nominal: tuple[float, float] = (2132.0, 79100.0)
    coupling_nominal: float = 0.10
    accel_limit: float = 20.0
    reference_limit_rad: float = 0.35
    interpolation: str = 'linear'

    def __post_init__(self) -> None:
        """Validate the gains."""
        m = tuple(float(v) for v in self.m_nominal)
        if len(m) != N_AXES or not all(math.isfinite(v) and v > 0.0 for v in m):
            raise InnerLoopError(f'm_nominal: two positive finite values expected, got {self.m_nominal!r}')
        object.__setattr__(self, 'm_nominal', m)
        if self.interpolation not in INTERPOLATIONS:
            raise InnerLoopError(
                f'interpolation: one of {INTERPOLATIONS} expected, got {self.interpolation!r}')
        if not (math.isfinite(self.coupling_nominal) and abs(self.coupling_nominal) < 1.0):
            raise InnerLoopError(f'coupling_nominal: |c_u| < 1 expected, got {self.coupling_nominal!r}')
        for name in ('kp', 'accel_limit', 'reference_limit_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InnerLoopError(f'{name}: positive finite value expected, got {value!r}')
        if not (math.isfinite(self.kd) and self.kd >= 0.0):
            raise InnerLoopError(f'kd: non-negative finite value expected, got {self.kd!r}')

    @property
    def acceleration_matrix(self) -> np.ndarray:
        """Nominal M̂ with α = M̂·τ, rad/s² per N·m."""
        m1, m2 = self.m_nominal
        cu = self.coupling_nominal
        return np.array([[m1, cu * m2], [cu * m1, m2]])

    def natural_frequency_hz(self) -> float:
        """ω_n/2π of the continuous loop, Hz."""
        return math.sqrt(self.kp) / (2.0 * math.pi)

    def damping(self, friction: float = 0.5) -> float:
        """Damping ratio (K_d + b)/(2√K_p) of the continuous loop for the friction b (1/s)."""
        return (self.kd + friction) / (2.0 * math.sqrt(self.kp))


class InnerPositionLoop:
    """The PD position loop of both joints.

    Args:
        params: the gains.
    """

    def __init__(self, params: InnerLoopParameters | None = None) -> None:
        """Start with the reference at zero, not holding."""
        self.params = params or InnerLoopParameters()
        self._m_inv = np.linalg.inv(self.params.acceleration_matrix)
        self.reset()

    def reset(self) -> None:
        """Reference zero, not holding, counters zero."""
        self.reference = np.zeros(N_AXES)      # the target of the current ramp, rad
        self.holding = False
        self.saturated = np.zeros(N_AXES, dtype=bool)
        self.saturation_count = 0
        self._last_q: np.ndarray | None = None
        self._last_qd: np.ndarray | None = None
        self._last_t: float | None = None
        self._ramp_from = np.zeros(N_AXES)
        self._ramp_start: float | None = None
        self._ramp_length = 0.0
        self._pending = False
        self._js_period: float | None = None

    def reference_at(self, t: float | None) -> np.ndarray:
        """The reference the loop tracks at time ``t`` (s): the ramp's value, or its target, rad."""
        if self._pending:
            return self._ramp_from.copy()
        if t is None or self._ramp_start is None or self._ramp_length <= 0.0:
            return self.reference.copy()
        frac = min(max((t - self._ramp_start) / self._ramp_length, 0.0), 1.0)
        return self._ramp_from + frac * (self.reference - self._ramp_from)

    def set_reference(self, reference: ArrayLike, frame_period: float | None = None) -> np.ndarray:
        """Set the joint-angle reference r (rad), clipped to ±reference_limit_rad; leaves the hold mode.

        With ``interpolation='linear'`` and a ``frame_period`` (s, the interval between the frames that
        produce the references) longer than 1.5 joint-state periods, the loop ramps from where it is to
        ``r`` over ``frame_period``, starting at the next joint-state sample; otherwise it steps at once.

        Returns:
            The reference actually set (rad).
        """
        r = np.asarray(reference, dtype=float)
        if r.shape != (N_AXES,) or not np.all(np.isfinite(r)):
            raise InnerLoopError(f'reference: two finite values expected, got {reference!r}')
        lim = self.params.reference_limit_rad
        self._ramp_from = self.reference_at(self._last_t)
        self.reference = np.clip(r, -lim, lim)
        self._pending = (
            self.params.interpolation == 'linear' and frame_period is not None and self._js_period is not None
            and 1.5 * self._js_period < frame_period <= 1.0
        )
        self._ramp_length = float(frame_period) if self._pending else 0.0
        self.holding = False
        return self.reference.copy()

    def hold(self, joint_angle: ArrayLike | None = None) -> np.ndarray:
        """Safe mode: hold the given joint angle (default: the last one measured), rad, at once.

        Returns:
            The reference now held (rad).
        """
        if joint_angle is None:
            q = self._last_q if self._last_q is not None else self.reference
        else:
            q = np.asarray(joint_angle, dtype=float)
        if not self.holding or joint_angle is not None:
            lim = self.params.reference_limit_rad
            self.reference = np.clip(np.where(np.isfinite(q), q, self.reference), -lim, lim)
        self._ramp_from = self.reference.copy()
        self._pending = False
        self._ramp_length = 0.0
        self.holding = True
        return self.reference.copy()

    def _start_pending_ramp(self, t: float | None) -> None:
        if not self._pending:
            return
        self._pending = False
        if t is None:
            self._ramp_length = 0.0
        self._ramp_start = t

    def acceleration(self, joint_angle: ArrayLike, joint_rate: ArrayLike,
                     t: float | None = None) -> np.ndarray:
        """Commanded acceleration K_p(r(t) − q) − K_d q', clipped, rad/s²."""
        q = np.asarray(joint_angle, dtype=float)
        qd = np.asarray(joint_rate, dtype=float)
        p = self.params
        alpha = p.kp * (self.reference_at(t) - q) - p.kd * qd
        self.saturated = np.abs(alpha) > p.accel_limit
        self.saturation_count += int(np.count_nonzero(self.saturated))
        return np.clip(alpha, -p.accel_limit, p.accel_limit)

    def command(self, joint_angle: ArrayLike, joint_rate: ArrayLike, t: float | None = None) -> np.ndarray:
        """Torque for the measured joint angle (rad) and rate (rad/s) at time ``t`` (s), N·m [pan, tilt].

        Non-finite measurements give zero commanded acceleration on that axis (the caller counts them).
        Without ``t`` the reference is not interpolated.
        """
        q = np.asarray(joint_angle, dtype=float)
        qd = np.asarray(joint_rate, dtype=float)
        if q.shape != (N_AXES,) or qd.shape != (N_AXES,):
            raise InnerLoopError(f'joint angle/rate: shape (2,) expected, got {q.shape}, {qd.shape}')
        self._start_pending_ramp(t)
        if t is not None:
            if self._last_t is not None and t > self._last_t:
                self._js_period = t - self._last_t
            self._last_t = t
        ok = np.isfinite(q) & np.isfinite(qd)
        self._last_q = np.where(ok, q, self._last_q if self._last_q is not None else 0.0)
        self._last_qd = np.where(ok, qd, 0.0)
        alpha = self.acceleration(np.where(ok, q, 0.0), np.where(ok, qd, 0.0), t)
        return self._m_inv @ np.where(ok, alpha, 0.0)

    def command_last(self) -> np.ndarray:
        """Torque for the last measured joint state with the reference now, N·m (zero before any sample).

        Used right after the reference changes (a new vision frame), so the command follows at once
        (the ramp towards a new reference starts at the next joint-state sample).
        """
        if self._last_q is None or self._last_qd is None:
            return np.zeros(N_AXES)
        return self._m_inv @ self.acceleration(self._last_q, self._last_qd, self._last_t)
