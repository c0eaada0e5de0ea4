"""Online estimation of the disturbance frequencies, for the frequency-adaptive basis of the ASC.

The paper's fixed Fourier basis (eq. 11) only represents harmonics of its fundamental. Real base motion
is not so obliging, so the extension places the basis pairs on frequencies estimated from the data: the
base angle θ̂ = x̃ − q (the camera angle measured by the vision minus the RVDT angle at the capture
instant) is exactly the effective base angle, whether control is on or off.

Method (:func:`estimate_tones`), on a sliding window of samples at their real stamps, all channels at
once (the axes share frequencies: the base coupling c_d puts each axis's tones on the other):

1. fit a constant and a linear trend per channel by least squares;
2. greedily add the peak of the Hann-windowed periodogram of the residual (summed over channels, on a
   grid of a quarter of the window's resolution, in [min_hz, max_hz]);
3. refine all frequencies jointly by nonlinear least squares (variable projection: the amplitudes are
   linear and solved for inside), then accept the new tone only if its amplitude on some channel reaches
   ``min_amplitude`` and ``relative_amplitude`` of the strongest tone; stop at ``max_tones``.

:class:`FrequencyEstimator` buffers samples and re-estimates every ``update_interval_s``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares


class FrequencyError(ValueError):
    """Invalid estimator parameters or samples."""


@dataclass(frozen=True)
class FrequencyEstimatorParameters:
    """Parameters of the online frequency estimator.

    Attributes:
        window_s: length of the data window, s (> 0).
        update_interval_s: time between two estimates, s (> 0).
        min_span_s: shortest data span before the first estimate, s (0 < min_span_s ≤ window_s).
        min_hz: lowest frequency searched, Hz (> 0).
        max_hz: highest frequency searched, Hz (> min_hz).
        max_tones: most tones reported (≥ 1).
        min_amplitude: smallest accepted tone amplitude, in the unit of the samples (rad) (≥ 0).
        relative_amplitude: smallest accepted amplitude as a share of the strongest tone's, 1 (0 … 1).
        min_sample_interval_s: samples closer than this to the last one kept are skipped (decimation for
            fast cameras: about 10 samples/s are plenty below ``max_hz``), s (≥ 0).
        max_gap_s: a sample more than this after the previous one restarts the window (the samples before
            the gap are dropped), s (> ``min_sample_interval_s``). A window with a hole in it (a target
            loss and its re-lock transient) lets the fit trade phase across the hole for frequency and
            report spurious tones; the window refills in ``min_span_s`` and the caller keeps its last
            frequencies meanwhile.
    """

    window_s: float = 20.0
    update_interval_s: float = 1.0
    min_span_s: float = 6.0
    min_hz: float = 0.08
    max_hz: float = 1.2
    max_tones: int = 4
    min_amplitude: float = 2.0e-4
    relative_amplitude: float = 0.03
    min_sample_interval_s: float = 0.09
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        """Validate the fields.

        Raises:
            FrequencyError: a field out of range (named).
        """
        for name in ('window_s', 'update_interval_s', 'min_span_s', 'min_hz', 'max_hz'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise FrequencyError(f'freq {name}: must be finite and > 0, got {value!r}')
        if self.min_span_s > self.window_s:
            raise FrequencyError(
                f'freq min_span_s: must not exceed window_s ({self.min_span_s} > {self.window_s})'
            )
        if self.max_hz <= self.min_hz:
            raise FrequencyError(f'freq max_hz: must exceed min_hz ({self.max_hz} <= {self.min_hz})')
        if isinstance(self.max_tones, bool) or not isinstance(self.max_tones, int) or self.max_tones < 1:
            raise FrequencyError(f'freq max_tones: must be an integer >= 1, got {self.max_tones!r}')
        if not (math.isfinite(self.min_amplitude) and self.min_amplitude >= 0.0):
            raise FrequencyError(f'freq min_amplitude: must be finite and >= 0, got {self.min_amplitude!r}')
        interval = self.min_sample_interval_s
        if not (math.isfinite(interval) and 0.0 <= interval < self.min_span_s):
            raise FrequencyError(f'freq min_sample_interval_s: must be in [0, min_span_s), got {interval!r}')
        if not (math.isfinite(self.max_gap_s) and self.max_gap_s > interval):
            raise FrequencyError(
                f'freq max_gap_s: must be finite and > min_sample_interval_s ({interval}), '
                f'got {self.max_gap_s!r}'
            )
        if not 0.0 <= self.relative_amplitude <= 1.0:
            raise FrequencyError(
                f'freq relative_amplitude: must be in [0, 1], got {self.relative_amplitude!r}'
            )


@dataclass(frozen=True)
class ToneEstimate:
    """Result of one estimate.

    Attributes:
        frequencies_hz: tone frequencies, Hz, ascending, shape (K,).
        amplitudes: amplitude per tone and channel, unit of the samples, shape (K, C).
        residual_rms: RMS of what the model leaves, unit of the samples.
    """

    frequencies_hz: np.ndarray
    amplitudes: np.ndarray
    residual_rms: float


def _design(tt: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    cols = [np.ones_like(tt), tt]
    for f in freqs:
        w = 2.0 * math.pi * f * tt
        cols.append(np.cos(w))
        cols.append(np.sin(w))
    return np.stack(cols, axis=1)


def _fit(tt: np.ndarray, y: np.ndarray, freqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    A = _design(tt, freqs)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    return coef, y - A @ coef


def estimate_tones(t: ArrayLike, y: ArrayLike, params: FrequencyEstimatorParameters) -> ToneEstimate:
    """Estimate the tones in samples ``y`` (N, C) taken at times ``t`` (N,) (s).

    Args:
        t: sample times, s, increasing (need not be uniform).
        y: samples, one column per channel.
        params: search range, acceptance thresholds, most tones.

    Returns:
        The accepted tones (possibly none).

    Raises:
        FrequencyError: shapes that do not match, fewer than 8 samples, or non-finite values.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if t.ndim != 1 or y.shape[0] != t.size:
        raise FrequencyError(f'estimate_tones: {t.size} times for {y.shape[0]} samples')
    if t.size < 8:
        raise FrequencyError(f'estimate_tones: at least 8 samples needed, got {t.size}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise FrequencyError('estimate_tones: non-finite samples')
    tt = t - 0.5 * (t[0] + t[-1])
    span = float(t[-1] - t[0])
    resolution = 1.0 / max(span, 1e-9)
    grid = np.arange(params.min_hz, params.max_hz + 1e-12, 0.25 * resolution)
    window = 0.5 - 0.5 * np.cos(2.0 * math.pi * (t - t[0]) / max(span, 1e-9))
    freqs = np.zeros(0)
    coef, resid = _fit(tt, y, freqs)

    def residuals(f: np.ndarray) -> np.ndarray:
        return _fit(tt, y, f)[1].ravel()

    accepted = np.zeros(0)
    window_sum = float(np.sum(window))
    strongest = 0.0
    for _ in range(params.max_tones):
        kernel = np.exp(-2j * math.pi * np.outer(grid, tt))  # (G, N)
        spectrum = kernel @ (window[:, None] * resid)  # (G, C)
        power = np.sum(np.abs(spectrum) ** 2, axis=1)
        for f in accepted:
            power[np.abs(grid - f) < 0.7 * resolution] = 0.0
        if not np.any(power > 0.0):
            break
        peak = int(np.argmax(power))
        # Amplitude the windowed periodogram implies for the peak (a sinusoid of amplitude A gives
        # |X| = A·Σw/2): skip the nonlinear fit when it is clearly below the acceptance thresholds.
        rough = float(np.max(2.0 * np.abs(spectrum[peak]) / window_sum))
        if rough < 0.5 * max(params.min_amplitude, params.relative_amplitude * strongest):
            break
        trial = np.r_[accepted, grid[peak]]
        lo = np.full(trial.size, params.min_hz)
        hi = np.full(trial.size, params.max_hz)
        try:
            sol = least_squares(residuals, np.clip(trial, lo, hi), bounds=(lo, hi), x_scale=resolution,
                                method='trf', max_nfev=50)
            refined = sol.x
        except (ValueError, np.linalg.LinAlgError):
            refined = trial
        coef_t, resid_t = _fit(tt, y, refined)
        amps = np.hypot(coef_t[2::2], coef_t[3::2])  # (K, C)
        strongest = float(np.max(amps))
        new_amp = float(np.max(amps[-1]))
        close = np.any(np.abs(refined[:-1] - refined[-1]) < 0.3 * resolution) if refined.size > 1 else False
        if close or new_amp < params.min_amplitude or new_amp < params.relative_amplitude * strongest:
            break
        accepted, coef, resid = refined, coef_t, resid_t
    if accepted.size == 0:
        return ToneEstimate(np.zeros(0), np.zeros((0, y.shape[1])), float(np.sqrt(np.mean(resid**2))))
    amps = np.hypot(coef[2::2], coef[3::2])
    order = np.argsort(accepted)
    return ToneEstimate(accepted[order], amps[order], float(np.sqrt(np.mean(resid**2))))


class FrequencyEstimator:
    """Sliding-window tone estimator fed one sample at a time.

    Args:
        params: estimator parameters.
        channels: number of channels per sample (the ASC: 2, pan and tilt).
    """

    def __init__(self, params: FrequencyEstimatorParameters | None = None, channels: int = 1) -> None:
        """Create an empty estimator."""
        self.params = params if params is not None else FrequencyEstimatorParameters()
        if channels < 1:
            raise FrequencyError(f'channels: must be >= 1, got {channels}')
        self.channels = channels
        self.reset()

    def reset(self) -> None:
        """Drop every sample and estimate."""
        self._t: deque[float] = deque()
        self._y: deque[np.ndarray] = deque()
        self._next_estimate: float | None = None
        self.latest: ToneEstimate | None = None
        self.estimates_made = 0
        self.restarts = 0

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Frequencies of the latest estimate, Hz (empty before the first)."""
        return np.zeros(0) if self.latest is None else self.latest.frequencies_hz.copy()

    def add(self, t: float, y: ArrayLike) -> None:
        """Add one sample ``y`` (channels,) at time ``t`` (s); non-finite or early samples are ignored.

        A sample more than ``max_gap_s`` after the previous one starts the window afresh.
        """
        value = np.asarray(y, dtype=float).reshape(self.channels)
        if not (math.isfinite(t) and np.all(np.isfinite(value))):
            return
        if self._t and t < self._t[-1] + max(self.params.min_sample_interval_s, 1e-12):
            return
        if self._t and t - self._t[-1] > self.params.max_gap_s:
            self._t.clear()
            self._y.clear()
            self.restarts += 1
        self._t.append(float(t))
        self._y.append(value)
        while self._t and self._t[0] < t - self.params.window_s:
            self._t.popleft()
            self._y.popleft()

    def poll(self, t: float) -> bool:
        """Estimate again if ``update_interval_s`` has passed and enough data is buffered.

        Returns:
            True when a new estimate was made (read :attr:`frequencies_hz`).
        """
        if len(self._t) < 8 or self._t[-1] - self._t[0] < self.params.min_span_s:
            return False
        if self._next_estimate is not None and t < self._next_estimate:
            return False
        self._next_estimate = t + self.params.update_interval_s
        self.latest = estimate_tones(np.fromiter(self._t, float), np.stack(self._y), self.params)
        self.estimates_made += 1
        return True
