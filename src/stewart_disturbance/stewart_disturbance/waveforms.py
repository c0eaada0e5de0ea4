"""Base-motion waveforms of the Stewart platform: the disturbance d_k(t) of the paper's eq. 1.

The paper (Section 4) shakes the pan/tilt base with sinusoids at 0.3, 0.5 and 0.6 Hz and with the two-tone
sums 0.3 + 0.5 Hz and 0.4 + 0.6 Hz. This module generates those and, for realistic excitation, chirps,
a band-limited random sea-state motion and the replay of a recorded trajectory. Every component gives its
value, rate and acceleration analytically, so that the plant's d_k(t) = θ_k''(t) needs no numerical
differentiation. A smooth (quintic, C²) envelope ramps the motion in and out.

Units: radians (roll, pitch, yaw) and metres (x, y, z); seconds; Hz only in names that say ``_hz``.
Axes are in the order of :data:`AXES`; the pose is the displacement of the top platform from its home
pose, REP-103, orientation R = Rz(yaw)·Ry(pitch)·Rx(roll).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

AXES: tuple[str, ...] = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')
"""Axis names, in the order of every 6-vector of this package."""

ROTATION_AXES = frozenset({'roll', 'pitch', 'yaw'})
TWO_PI = 2.0 * math.pi


class WaveformError(ValueError):
    """A waveform description that cannot be built (bad value, unknown key, unreadable file)."""


def _finite(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise WaveformError(f'{name}: expected a number, got {value!r}') from exc
    if not math.isfinite(v):
        raise WaveformError(f'{name}: must be finite, got {value!r}')
    return v


@dataclass(frozen=True)
class MotionSample:
    """Base motion at one instant (arrays of shape (6,)) or at N instants (shape (6, N)), in AXES order.

    Attributes:
        value: displacement from home, m (x, y, z) and rad (roll, pitch, yaw).
        rate: time derivative of ``value``, m/s and rad/s (Euler-angle rates, not body rates).
        accel: second time derivative of ``value``, m/s² and rad/s².
    """

    value: np.ndarray
    rate: np.ndarray
    accel: np.ndarray


# --------------------------------------------------------------------------------------------------------
# Components


@dataclass(frozen=True)
class Tone:
    """One sinusoid a·sin(2π f τ + φ).

    Attributes:
        amplitude: a, rad or m.
        frequency: f, Hz (≥ 0).
        phase: φ, rad.
    """

    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        _finite('amplitude', self.amplitude)
        _finite('phase', self.phase)
        if not _finite('frequency', self.frequency) >= 0.0:
            raise WaveformError(f'frequency: must be >= 0 Hz, got {self.frequency}')


class ChirpMethod(StrEnum):
    """Frequency law of a chirp."""

    LINEAR = 'linear'
    LOG = 'log'


@dataclass(frozen=True)
class Chirp:
    """A swept sine a·sin(φ(τ) + φ0) from f0 to f1 over ``duration``, then a steady tone at f1.

    Linear: f(τ) = f0 + (f1 − f0) τ / T. Logarithmic: f(τ) = f0 (f1/f0)^(τ/T). Before τ = 0 the tone is
    at f0. Rate and acceleration are analytic; the acceleration has a step where the sweep ends (τ = T)
    because df/dτ drops to zero there.

    Attributes:
        amplitude: a, rad or m.
        start_frequency: f0, Hz (> 0 for the log law).
        stop_frequency: f1, Hz.
        duration: T, s (> 0).
        method: linear or log.
        phase: φ0, rad.
    """

    amplitude: float
    start_frequency: float
    stop_frequency: float
    duration: float
    method: ChirpMethod = ChirpMethod.LINEAR
    phase: float = 0.0

    def __post_init__(self) -> None:
        _finite('amplitude', self.amplitude)
        _finite('phase', self.phase)
        f0 = _finite('start_frequency', self.start_frequency)
        f1 = _finite('stop_frequency', self.stop_frequency)
        if f0 < 0.0 or f1 < 0.0:
            raise WaveformError(f'chirp frequencies must be >= 0 Hz, got f0={f0}, f1={f1}')
        if not _finite('duration', self.duration) > 0.0:
            raise WaveformError(f'duration: must be > 0 s, got {self.duration}')
        try:
            object.__setattr__(self, 'method', ChirpMethod(self.method))
        except ValueError as exc:
            raise WaveformError(f"method: must be 'linear' or 'log', got {self.method!r}") from exc
        if self.method is ChirpMethod.LOG and (f0 <= 0.0 or f1 <= 0.0):
            raise WaveformError(f'a log chirp needs f0 > 0 and f1 > 0, got f0={f0}, f1={f1}')

    def _phase(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phase φ(τ) (rad), its rate 2π f(τ) (rad/s) and its acceleration (rad/s²)."""
        f0, f1, T = self.start_frequency, self.stop_frequency, self.duration
        inside = (tau >= 0.0) & (tau <= T)
        tc = np.clip(tau, 0.0, T)
        if self.method is ChirpMethod.LINEAR:
            k = (f1 - f0) / T
            ph_c = TWO_PI * (f0 * tc + 0.5 * k * tc * tc)
            f_c = f0 + k * tc
            df = np.where(inside, TWO_PI * k, 0.0)
        else:
            lk = math.log(f1 / f0)
            if abs(lk) < 1e-12:
                ph_c = TWO_PI * f0 * tc
                f_c = np.full_like(tc, f0)
                df = np.zeros_like(tc)
            else:
                g = np.exp(lk * tc / T)
                ph_c = TWO_PI * f0 * T / lk * (g - 1.0)
                f_c = f0 * g
                df = np.where(inside, TWO_PI * f_c * lk / T, 0.0)
        # Outside [0, T] the frequency holds at f(0) or f(T); the phase continues linearly.
        ph = ph_c + TWO_PI * f_c * (tau - tc)
        return ph, TWO_PI * f_c, df

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, rate and acceleration at local times ``tau`` (s)."""
        ph, w, dw = self._phase(tau)
        s = np.sin(ph + self.phase)
        c = np.cos(ph + self.phase)
        a = self.amplitude
        return a * s, a * w * c, a * (dw * c - w * w * s)


@dataclass(frozen=True)
class SeaState:
    """Band-limited random motion with a Pierson–Moskowitz / JONSWAP spectrum shape, as a sum of tones.

    The angle (or displacement) spectrum has the JONSWAP shape
    S(f) ∝ f⁻⁵ exp(−5/4 (f_p/f)⁴) γ^exp(−(f − f_p)² / (2 σ² f_p²)), σ = 0.07 (f ≤ f_p) or 0.09,
    which is the Pierson–Moskowitz spectrum for γ = 1. It is sampled by ``n_tones`` tones, one per equal
    frequency bin of [f_min, f_max] at a seeded random frequency inside the bin (so the sum does not repeat),
    with amplitude √(2 S(f_i) Δf) scaled so that the total RMS is ``rms``, and seeded random phases.
    As a finite sum of tones it has analytic derivatives and a hard bound (the sum of amplitudes).

    Attributes:
        rms: RMS of the motion, rad or m (> 0).
        peak_frequency: f_p, Hz (> 0).
        gamma: JONSWAP peak enhancement γ (1 = Pierson–Moskowitz, 3.3 = typical JONSWAP), ≥ 1.
        n_tones: number of tones (≥ 1).
        min_frequency: f_min, Hz; default 0.5 f_p.
        max_frequency: f_max, Hz; default 3 f_p.
        seed: seed of the random frequencies and phases.
    """

    rms: float
    peak_frequency: float
    gamma: float = 1.0
    n_tones: int = 64
    min_frequency: float | None = None
    max_frequency: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not _finite('rms', self.rms) > 0.0:
            raise WaveformError(f'rms: must be > 0, got {self.rms}')
        fp = _finite('peak_frequency', self.peak_frequency)
        if not fp > 0.0:
            raise WaveformError(f'peak_frequency: must be > 0 Hz, got {fp}')
        if not _finite('gamma', self.gamma) >= 1.0:
            raise WaveformError(f'gamma: must be >= 1, got {self.gamma}')
        if int(self.n_tones) != self.n_tones or not 1 <= int(self.n_tones) <= 10000:
            raise WaveformError(f'n_tones: must be an integer in [1, 10000], got {self.n_tones}')
        lo = 0.5 * fp if self.min_frequency is None else _finite('min_frequency', self.min_frequency)
        hi = 3.0 * fp if self.max_frequency is None else _finite('max_frequency', self.max_frequency)
        if not 0.0 < lo < hi:
            raise WaveformError(f'sea-state band must satisfy 0 < f_min < f_max, got [{lo}, {hi}] Hz')
        object.__setattr__(self, 'min_frequency', lo)
        object.__setattr__(self, 'max_frequency', hi)
        object.__setattr__(self, 'n_tones', int(self.n_tones))

    def spectrum(self, frequency: np.ndarray) -> np.ndarray:
        """Un-normalised spectrum shape S(f) at ``frequency`` (Hz)."""
        f = np.asarray(frequency, dtype=float)
        fp = self.peak_frequency
        sigma = np.where(f <= fp, 0.07, 0.09)
        enhancement = self.gamma ** np.exp(-((f - fp) ** 2) / (2.0 * sigma**2 * fp**2))
        return f**-5.0 * np.exp(-1.25 * (fp / f) ** 4) * enhancement

    def tones(self) -> tuple[Tone, ...]:
        """The tones that realise this sea state (deterministic for a given seed)."""
        rng = np.random.default_rng(self.seed)
        edges = np.linspace(self.min_frequency, self.max_frequency, self.n_tones + 1)
        df = edges[1] - edges[0]
        freqs = edges[:-1] + rng.uniform(0.0, 1.0, self.n_tones) * df
        phases = rng.uniform(0.0, TWO_PI, self.n_tones)
        amps = np.sqrt(2.0 * self.spectrum(freqs) * df)
        amps *= self.rms / math.sqrt(0.5 * float(np.sum(amps**2)))
        return tuple(Tone(float(a), float(f), float(p)) for a, f, p in zip(amps, freqs, phases))


@dataclass(frozen=True, eq=False)
class Replay:
    """Replay of a recorded trajectory, interpolated by a C² cubic spline with clamped (zero-rate) ends.

    Local time τ = 0 is the first sample. Before the first and after the last sample the value holds at
    the end value with zero rate and acceleration (the rate is continuous there, the acceleration steps).

    Attributes:
        times: sample times, s, strictly increasing (≥ 4 samples).
        values: samples, rad or m.
    """

    times: np.ndarray
    values: np.ndarray
    _spline: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(self.times, dtype=float).ravel()
        v = np.asarray(self.values, dtype=float).ravel()
        if t.size != v.size:
            raise WaveformError(f'replay: {t.size} times but {v.size} values')
        if t.size < 4:
            raise WaveformError(f'replay: need at least 4 samples, got {t.size}')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise WaveformError('replay: times and values must be finite')
        if not np.all(np.diff(t) > 0.0):
            raise WaveformError('replay: times must be strictly increasing')
        t = t - t[0]
        object.__setattr__(self, 'times', t)
        object.__setattr__(self, 'values', v)
        object.__setattr__(self, '_spline', CubicSpline(t, v, bc_type='clamped'))

    @classmethod
    def from_csv(cls, path: str | Path, column: str, time_column: str = 't', scale: float = 1.0) -> Replay:
        """Read ``time_column`` and ``column`` of a CSV file with a header row.

        Args:
            path: CSV file.
            column: name of the value column.
            time_column: name of the time column (s).
            scale: factor applied to the values (e.g. π/180 for degrees).

        Raises:
            WaveformError: the file is unreadable or a column is missing or not numeric.
        """
        try:
            with open(path, newline='') as f:
                rows = list(csv.DictReader(f))
        except OSError as exc:
            raise WaveformError(f'replay: cannot read {path}: {exc}') from exc
        if not rows:
            raise WaveformError(f'replay: {path} has no data rows')
        for name in (time_column, column):
            if name not in rows[0]:
                raise WaveformError(f'replay: {path} has no column {name!r} (columns: {list(rows[0])})')
        try:
            t = np.array([float(r[time_column]) for r in rows])
            v = np.array([float(r[column]) for r in rows]) * scale
        except (TypeError, ValueError) as exc:
            raise WaveformError(f'replay: {path}: non-numeric value: {exc}') from exc
        return cls(t, v)

    def evaluate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, rate and acceleration at local times ``tau`` (s)."""
        end = self.times[-1]
        inside = (tau >= 0.0) & (tau <= end)
        tc = np.clip(tau, 0.0, end)
        sp = self._spline
        return sp(tc), np.where(inside, sp(tc, 1), 0.0), np.where(inside, sp(tc, 2), 0.0)


# --------------------------------------------------------------------------------------------------------
# Envelope


def _smoothstep(u: float) -> tuple[float, float, float]:
    """Quintic smoothstep S(u) = 10u³ − 15u⁴ + 6u⁵ on [0, 1] and its first two derivatives in u."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def _smoothstep_array(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    return (u2 * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u2 * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


@dataclass(frozen=True)
class Envelope:
    """Smooth on/off envelope e(t) = S((t − start)/ramp_in) · S((stop − t)/ramp_out), S quintic (C²).

    A zero ramp is a step. The envelope is 0 before ``start`` and from ``stop`` on.

    Attributes:
        start: motion start, s of motion time.
        ramp_in: ramp-in duration, s (≥ 0).
        ramp_out: ramp-out duration, s (≥ 0), ending at ``stop``.
        stop: end of the motion, s (``math.inf``: never); must leave room for both ramps.
    """

    start: float = 0.0
    ramp_in: float = 0.0
    ramp_out: float = 0.0
    stop: float = math.inf

    def __post_init__(self) -> None:
        _finite('start_s', self.start)
        for name, v in (('ramp_in_s', self.ramp_in), ('ramp_out_s', self.ramp_out)):
            if not _finite(name, v) >= 0.0:
                raise WaveformError(f'{name}: must be >= 0 s, got {v}')
        if math.isnan(self.stop) or self.stop == -math.inf:
            raise WaveformError(f'stop_s: must be a time or inf, got {self.stop}')
        if self.stop < self.start:
            raise WaveformError(f'stop_s ({self.stop}) is before start_s ({self.start})')

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """e, de/dt (1/s), d²e/dt² (1/s²) at motion time ``t`` (s)."""
        if t < self.start or t >= self.stop:
            return 0.0, 0.0, 0.0
        if self.ramp_in > 0.0:
            a, da, dda = _smoothstep((t - self.start) / self.ramp_in)
            da /= self.ramp_in
            dda /= self.ramp_in * self.ramp_in
        else:
            a, da, dda = 1.0, 0.0, 0.0
        if self.ramp_out > 0.0 and self.stop != math.inf:
            b, db, ddb = _smoothstep((self.stop - t) / self.ramp_out)
            db = -db / self.ramp_out
            ddb /= self.ramp_out * self.ramp_out
        else:
            b, db, ddb = 1.0, 0.0, 0.0
        return a * b, da * b + a * db, dda * b + 2.0 * da * db + a * ddb

    def evaluate_array(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`evaluate`."""
        on = (t >= self.start) & (t < self.stop)
        if self.ramp_in > 0.0:
            a, da, dda = _smoothstep_array((t - self.start) / self.ramp_in)
            da = da / self.ramp_in
            dda = dda / (self.ramp_in * self.ramp_in)
        else:
            a, da, dda = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
        if self.ramp_out > 0.0 and self.stop != math.inf:
            b, db, ddb = _smoothstep_array((self.stop - t) / self.ramp_out)
            db = -db / self.ramp_out
            ddb = ddb / (self.ramp_out * self.ramp_out)
        else:
            b, db, ddb = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
        return (np.where(on, a * b, 0.0), np.where(on, da * b + a * db, 0.0),
                np.where(on, dda * b + 2.0 * da * db + a * ddb, 0.0))


# --------------------------------------------------------------------------------------------------------
# Base motion

Component = Tone | Chirp | SeaState | Replay


class BaseMotion:
    """Six-axis base motion: per axis a sum of components, times a smooth envelope.

    Waveform components see local time τ = t − start, so tone phases and chirps count from the start of
    the motion. The result is y(t) = e(t)·w(τ) with the product rule for the derivatives:
    y' = e'w + e w', y'' = e''w + 2e'w' + e w''.

    Args:
        components: axis name → sequence of components (:class:`Tone`, :class:`Chirp`, :class:`SeaState`,
            :class:`Replay`). Missing axes do not move.
        envelope: on/off envelope (default: always on, no ramps).

    Raises:
        WaveformError: an unknown axis or component type.
    """

    def __init__(self, components: Mapping[str, Sequence[Component]] | None = None,
                 envelope: Envelope | None = None) -> None:
        self.envelope = envelope if envelope is not None else Envelope()
        self.components: dict[str, tuple[Component, ...]] = {}
        amp, omega, phase, index = [], [], [], []
        self._others: list[tuple[int, Chirp | Replay]] = []
        for axis, comps in (components or {}).items():
            if axis not in AXES:
                raise WaveformError(f'unknown axis {axis!r} (axes: {", ".join(AXES)})')
            comps = tuple(comps)
            self.components[axis] = comps
            i = AXES.index(axis)
            for c in comps:
                if isinstance(c, SeaState):
                    tones: Sequence[Tone] = c.tones()
                elif isinstance(c, Tone):
                    tones = (c,)
                elif isinstance(c, Chirp | Replay):
                    self._others.append((i, c))
                    continue
                else:
                    raise WaveformError(f'{axis}: not a waveform component: {c!r}')
                for tone in tones:
                    amp.append(tone.amplitude)
                    omega.append(TWO_PI * tone.frequency)
                    phase.append(tone.phase)
                    index.append(i)
        self._amp = np.array(amp, dtype=float)
        self._omega = np.array(omega, dtype=float)
        self._phase = np.array(phase, dtype=float)
        self._select = np.zeros((6, len(amp)))
        self._select[index, np.arange(len(amp))] = 1.0
        self._amp_w = self._amp * self._omega
        self._amp_w2 = self._amp * self._omega**2

    @property
    def stop(self) -> float:
        """End of the motion, s of motion time (``math.inf``: never)."""
        return self.envelope.stop

    def finished(self, t: float) -> bool:
        """True from the end of the motion (``stop``) on."""
        return t >= self.envelope.stop

    def stopped_at(self, t: float) -> BaseMotion:
        """Return this motion ramped out over ``ramp_out`` from motion time ``t`` (never after its own stop).

        Args:
            t: motion time of the stop request, s.
        """
        env = self.envelope
        stop = min(env.stop, max(t, env.start) + env.ramp_out)
        motion = BaseMotion.__new__(BaseMotion)
        motion.__dict__.update(self.__dict__)
        motion.envelope = replace(env, stop=stop)
        return motion

    def _waveform(self, tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(tau, np.ndarray):
            arg = np.multiply.outer(self._omega, tau) + self._phase[:, None]
            s, c = np.sin(arg), np.cos(arg)
            w = self._select @ (self._amp[:, None] * s)
            dw = self._select @ (self._amp_w[:, None] * c)
            ddw = self._select @ (self._amp_w2[:, None] * s)
            ddw = -ddw
            tau_arr = tau
        else:
            arg = self._omega * tau + self._phase
            s, c = np.sin(arg), np.cos(arg)
            w = self._select @ (self._amp * s)
            dw = self._select @ (self._amp_w * c)
            ddw = -(self._select @ (self._amp_w2 * s))
            tau_arr = np.array([tau])
        for i, comp in self._others:
            v, r, a = comp.evaluate(tau_arr)
            if isinstance(tau, np.ndarray):
                w[i] += v
                dw[i] += r
                ddw[i] += a
            else:
                w[i] += v[0]
                dw[i] += r[0]
                ddw[i] += a[0]
        return w, dw, ddw

    def sample(self, t: float | np.ndarray) -> MotionSample:
        """Motion at motion time ``t``.

        Args:
            t: motion time, s: a float, or an array (or sequence) of N times.

        Returns:
            A :class:`MotionSample` with (6,) arrays for a float, (6, N) arrays for an array of times.
        """
        if not isinstance(t, float | int) and np.ndim(t) > 0:
            t = np.asarray(t, dtype=float).ravel()
            e, de, dde = self.envelope.evaluate_array(t)
            w, dw, ddw = self._waveform(t - self.envelope.start)
            return MotionSample(e * w, de * w + e * dw, dde * w + 2.0 * de * dw + e * ddw)
        t = float(t)
        e, de, dde = self.envelope.evaluate(t)
        if e == 0.0 and de == 0.0 and dde == 0.0:
            z = np.zeros(6)
            return MotionSample(z, z.copy(), z.copy())
        w, dw, ddw = self._waveform(t - self.envelope.start)
        return MotionSample(e * w, de * w + e * dw, dde * w + 2.0 * de * dw + e * ddw)

    # ----------------------------------------------------------------------------------------------------
    # Configuration

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | None, base_dir: str | Path | None = None) -> BaseMotion:
        """Build a motion from a mapping (a scenario's ``disturbance`` section or the node's parameters).

        Keys: an axis name (``x y z roll pitch yaw``) → a list of components (or one component, or
        null/empty for none); ``ramp_s`` (sets both ramps), ``ramp_in_s``, ``ramp_out_s``, ``start_s``,
        ``stop_s`` (null or absent: never); ``seed`` (default seed of sea-state components). A component
        is a mapping with ``kind`` (default ``tone``):

        - ``tone``: ``amplitude_deg`` | ``amplitude_rad`` (rotations) or ``amplitude_m`` (translations),
          ``frequency_hz``, ``phase_deg`` | ``phase_rad`` (default 0).
        - ``chirp``: amplitude as for a tone, ``f0_hz``, ``f1_hz``, ``duration_s``, ``method``
          (``linear`` | ``log``), ``phase_deg`` | ``phase_rad``.
        - ``sea``: ``rms_deg`` | ``rms_rad`` | ``rms_m``, ``peak_frequency_hz``, ``gamma``, ``n_tones``,
          ``f_min_hz``, ``f_max_hz``, ``seed``.
        - ``replay``: ``file`` (CSV with a header; relative to ``base_dir``), ``column`` (default: the
          axis name), ``time_column`` (default ``t``), ``unit`` (``deg`` | ``rad`` for rotations,
          default ``deg``; ``m`` for translations).

        Args:
            cfg: the mapping.
            base_dir: directory against which relative replay file names are resolved.

        Raises:
            WaveformError: an unknown key (named), a missing or invalid value.
        """
        cfg = dict(cfg or {})
        allowed = {*AXES, 'ramp_s', 'ramp_in_s', 'ramp_out_s', 'start_s', 'stop_s', 'seed'}
        for key in cfg:
            if key not in allowed:
                raise WaveformError(f'unknown key {key!r} (allowed: {", ".join(sorted(allowed))})')
        ramp = _finite('ramp_s', cfg.get('ramp_s', 0.0))
        stop = cfg.get('stop_s')
        envelope = Envelope(
            start=_finite('start_s', cfg.get('start_s', 0.0)),
            ramp_in=_finite('ramp_in_s', cfg.get('ramp_in_s', ramp)),
            ramp_out=_finite('ramp_out_s', cfg.get('ramp_out_s', ramp)),
            stop=math.inf if stop is None else _finite('stop_s', stop),
        )
        seed = cfg.get('seed', 0)
        components: dict[str, list[Component]] = {}
        for axis in AXES:
            spec = cfg.get(axis)
            if spec is None:
                continue
            if isinstance(spec, Mapping):
                spec = [spec]
            if isinstance(spec, str | bytes) or not isinstance(spec, Sequence):
                raise WaveformError(f'{axis}: expected a list of components, got {spec!r}')
            components[axis] = [_component(f'{axis}[{j}]', axis, c, seed, base_dir)
                                for j, c in enumerate(spec)]
        return cls(components, envelope)


_KIND_KEYS = {
    'tone': ('amplitude*', 'frequency_hz', 'phase_deg', 'phase_rad'),
    'chirp': ('amplitude*', 'f0_hz', 'f1_hz', 'duration_s', 'method', 'phase_deg', 'phase_rad'),
    'sea': ('rms*', 'peak_frequency_hz', 'gamma', 'n_tones', 'f_min_hz', 'f_max_hz', 'seed'),
    'replay': ('file', 'column', 'time_column', 'unit'),
}


def _allowed_keys(kind: str, axis: str) -> set[str]:
    """Keys of a component of ``kind`` on ``axis``: a starred stem takes the axis' unit suffixes."""
    suffixes = ('_deg', '_rad') if axis in ROTATION_AXES else ('_m',)
    keys = {'kind'}
    for k in _KIND_KEYS[kind]:
        keys.update(k[:-1] + s for s in suffixes) if k.endswith('*') else keys.add(k)
    return keys


def _unit_value(where: str, axis: str, spec: Mapping[str, Any], stem: str, required: bool) -> float | None:
    """Read ``<stem>_deg`` / ``<stem>_rad`` (rotation axes) or ``<stem>_m`` (translation axes) in SI."""
    rotation = axis in ROTATION_AXES
    keys = [f'{stem}_deg', f'{stem}_rad'] if rotation else [f'{stem}_m']
    present = [k for k in keys if k in spec]
    if len(present) > 1:
        raise WaveformError(f'{where}: give one of {present}, not both')
    if not present:
        if required:
            raise WaveformError(f'{where}: missing {" or ".join(keys)}')
        return None
    key = present[0]
    v = _finite(f'{where}.{key}', spec[key])
    return math.radians(v) if key.endswith('_deg') else v


def _component(where: str, axis: str, spec: Any, seed: Any, base_dir: str | Path | None) -> Component:
    if not isinstance(spec, Mapping):
        raise WaveformError(f'{where}: expected a mapping, got {spec!r}')
    kind = spec.get('kind', 'tone')
    if kind not in _KIND_KEYS:
        raise WaveformError(f'{where}: unknown kind {kind!r} (kinds: {", ".join(_KIND_KEYS)})')
    rotation = axis in ROTATION_AXES
    allowed = _allowed_keys(kind, axis)
    for key in spec:
        if key not in allowed:
            raise WaveformError(f'{where}: unknown key {key!r} for a {kind} on axis {axis} '
                                f'(allowed: {", ".join(sorted(allowed))})')

    def num(key: str, default: float | None = None) -> float:
        if key not in spec:
            if default is None:
                raise WaveformError(f'{where}: missing {key}')
            return default
        return _finite(f'{where}.{key}', spec[key])

    def phase() -> float:
        p = [k for k in ('phase_deg', 'phase_rad') if k in spec]
        if len(p) > 1:
            raise WaveformError(f'{where}: give phase_deg or phase_rad, not both')
        if not p:
            return 0.0
        v = _finite(f'{where}.{p[0]}', spec[p[0]])
        return math.radians(v) if p[0] == 'phase_deg' else v

    try:
        if kind == 'tone':
            return Tone(_unit_value(where, axis, spec, 'amplitude', True), num('frequency_hz'), phase())
        if kind == 'chirp':
            return Chirp(_unit_value(where, axis, spec, 'amplitude', True), num('f0_hz'), num('f1_hz'),
                         num('duration_s'), spec.get('method', 'linear'), phase())
        if kind == 'sea':
            n = spec.get('n_tones', 64)
            s = spec.get('seed', seed)
            if not isinstance(n, int) or isinstance(n, bool):
                raise WaveformError(f'{where}.n_tones: expected an integer, got {n!r}')
            if not isinstance(s, int) or isinstance(s, bool):
                raise WaveformError(f'{where}.seed: expected an integer, got {s!r}')
            return SeaState(_unit_value(where, axis, spec, 'rms', True), num('peak_frequency_hz'),
                            num('gamma', 1.0), n, spec.get('f_min_hz'), spec.get('f_max_hz'),
                            s + AXES.index(axis))
        # replay
        if 'file' not in spec:
            raise WaveformError(f'{where}: missing file')
        path = Path(str(spec['file']))
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        unit = spec.get('unit', 'deg' if rotation else 'm')
        allowed_units = ('deg', 'rad') if rotation else ('m',)
        if unit not in allowed_units:
            raise WaveformError(f'{where}.unit: must be one of {allowed_units} on axis {axis}, got {unit!r}')
        scale = math.pi / 180.0 if unit == 'deg' else 1.0
        return Replay.from_csv(path, str(spec.get('column', axis)), str(spec.get('time_column', 't')), scale)
    except WaveformError as exc:
        msg = str(exc)
        raise WaveformError(msg if msg.startswith(where) else f'{where}: {msg}') from None
