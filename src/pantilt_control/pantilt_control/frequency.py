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
   ``min_amplitude`` and ``relative_amplitude`` of the strongest tone; stop at ``max_tones``;
4. tell tones from broadband disturbance (:func:`tonality`): a component the fit placed is *tonal* when
   (a) removing it takes away at least ``min_purity_db`` of the power within ±``purity_band_bins``
   resolution bins around it (a sinusoid leaves only the background there; a peak of a random process,
   wider than one bin, leaves most of its power beside the fitted line), and (b) its complex amplitude
   fitted on the first and on the second half of the window agree within ``max_incoherence`` (a relative
   difference: a tone keeps amplitude and phase, a narrowband random process does not).
   Components that fail stay in the fit (they model the background the others are judged against) but
   are reported apart (``ToneEstimate.tonal`` False).

:class:`FrequencyEstimator` buffers samples, re-estimates every ``update_interval_s`` and reports a tone
(:attr:`FrequencyEstimator.frequencies_hz`) only once it has passed the tonal test in ``min_persistence``
estimates in a row: on broadband base motion (a sea state) it reports nothing, and the ASC then runs on
its feedback terms alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

#: A streak's anchor is the mean of its last estimates, at most this many: the reported frequency of a
#: confirmed tone (the single estimates of a tone in broadband noise scatter by a few mHz).
_ANCHOR_MEMORY = 10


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
        min_purity_db: tonal test (a): least share of the local power a tone must explain, dB
            (10 log10 of the power within the band before over after removing it; ≥ 0; 0 turns it off).
        purity_band_bins: half-width of that band in resolution bins (1/window span), 1 (≥ 0.5).
        max_incoherence: tonal test (b): largest relative difference between the tone's complex amplitudes
            fitted on the two halves of the window, 1 (> 0; ≥ 2 turns it off).
        min_persistence: estimates in a row a tone must pass the tonal test (within
            ``persistence_tolerance_bins`` of its streak's anchor) before :class:`FrequencyEstimator`
            reports it (≥ 1).
        persistence_tolerance_bins: how far, in resolution bins, an estimate may lie from the frequency
            where its streak began and still continue it (> 0).
        hold_purity_db: a confirmed tone stays reported while the estimate has a component within that
            tolerance whose purity reaches this, dB (0 ≤ hold_purity_db ≤ min_purity_db).
        strong_purity_db: a tone whose purity reaches this and whose incoherence is within a quarter of
            ``max_incoherence`` (a clean tone: 60–70 dB and 0.00 in the vision noise; sea-state components
            reached 25 dB on 20-s windows, tones inside the sea 27 dB, but Gaussian broadband noise 39 dB
            on a 10-s window, where four fitted lines overfit 100 samples) …, dB (≥ min_purity_db).
        strong_persistence: … is confirmed after this many passes in a row instead of
            ``min_persistence`` (1 ≤ strong_persistence ≤ min_persistence).
        hold_misses: a confirmed tone missing from this many estimates in a row is forgotten (and needs
            ``min_persistence`` passes again); before that it is reported again as soon as it is back (≥ 1).
        change_ratio: change detection. When the last estimate's components all passed the tonal test (or
            it has none: a base at rest), the samples that came after it are compared with its model
            extrapolated (constant, trend and the tones): when their RMS departure exceeds this many times
            the model's residual RMS over its own window and ``change_min_share`` of the strongest
            component's amplitude, the disturbance has changed (the
            base stopped or started, a tone stepped, its phase restarted) and the window restarts at them,
            so the next estimates see only the new motion instead of a mix of old and new, which the tonal
            test's two halves reject as incoherent until the old part has left the window (≥ 0; 0 = off).
            Until a fit of the new motion passes the tonal test (at most ``window_s``), the window is kept
            to 2 × ``min_span_s``: the 2-s ramp of a restarted disturbance, fitted as two beating tones,
            then leaves it within seconds.
            Fits that do not extrapolate are not judged: one with a broadband component, or with components
            on less than half of ``window_s`` (a sea state departed from such fits by up to 700 times their
            residual). A tone that stops departs by hundreds of times the residual of its fit.
        change_min_share: that share of the strongest tone's amplitude, 1 (≥ 0).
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
    min_purity_db: float = 10.0
    purity_band_bins: float = 2.0
    max_incoherence: float = 0.4
    min_persistence: int = 10
    persistence_tolerance_bins: float = 0.2
    hold_purity_db: float = 4.0
    hold_misses: int = 20
    strong_purity_db: float = 50.0
    strong_persistence: int = 2
    change_ratio: float = 20.0
    change_min_share: float = 0.2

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
        if not (math.isfinite(self.min_purity_db) and self.min_purity_db >= 0.0):
            raise FrequencyError(f'freq min_purity_db: must be finite and >= 0, got {self.min_purity_db!r}')
        if not (math.isfinite(self.purity_band_bins) and self.purity_band_bins >= 0.5):
            raise FrequencyError(
                f'freq purity_band_bins: must be finite and >= 0.5, got {self.purity_band_bins!r}'
            )
        if not (math.isfinite(self.max_incoherence) and self.max_incoherence > 0.0):
            raise FrequencyError(
                f'freq max_incoherence: must be finite and > 0, got {self.max_incoherence!r}'
            )
        if not (math.isfinite(self.persistence_tolerance_bins) and self.persistence_tolerance_bins > 0.0):
            raise FrequencyError(
                'freq persistence_tolerance_bins: must be finite and > 0, '
                f'got {self.persistence_tolerance_bins!r}'
            )
        if not (math.isfinite(self.hold_purity_db) and 0.0 <= self.hold_purity_db <= self.min_purity_db):
            raise FrequencyError(
                f'freq hold_purity_db: must be in [0, min_purity_db], got {self.hold_purity_db!r}'
            )
        misses = self.hold_misses
        if isinstance(misses, bool) or not isinstance(misses, int) or misses < 1:
            raise FrequencyError(f'freq hold_misses: must be an integer >= 1, got {self.hold_misses!r}')
        if not (math.isfinite(self.strong_purity_db) and self.strong_purity_db >= self.min_purity_db):
            raise FrequencyError(
                f'freq strong_purity_db: must be finite and >= min_purity_db, got {self.strong_purity_db!r}'
            )
        strong = self.strong_persistence
        if (isinstance(strong, bool) or not isinstance(strong, int) or strong < 1
                or (isinstance(self.min_persistence, int) and strong > self.min_persistence)):
            raise FrequencyError(
                f'freq strong_persistence: must be an integer in 1..min_persistence, got {strong!r}'
            )
        if (isinstance(self.min_persistence, bool) or not isinstance(self.min_persistence, int)
                or self.min_persistence < 1):
            raise FrequencyError(
                f'freq min_persistence: must be an integer >= 1, got {self.min_persistence!r}'
            )
        for name in ('change_ratio', 'change_min_share'):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise FrequencyError(f'freq {name}: must be finite and >= 0, got {value!r}')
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
        purity_db: tonal test (a) per tone, dB, shape (K,) (:func:`tonality`).
        incoherence: tonal test (b) per tone, 1, shape (K,).
        tonal: whether each tone passed both tests, shape (K,) bool.
        channel_purity_db: purity per tone and channel, dB, shape (K, C).
        center_s: the time origin of the model, s (the middle of the window).
        coefficients: the least-squares model, rows constant, trend (per s), then a cosine and a sine per
            tone in the order of ``frequencies_hz``; one column per channel, shape (2 + 2K, C).
    """

    frequencies_hz: np.ndarray
    amplitudes: np.ndarray
    residual_rms: float
    purity_db: np.ndarray = field(default_factory=lambda: np.zeros(0))
    incoherence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tonal: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    channel_purity_db: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    center_s: float = 0.0
    coefficients: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def predict(self, t: ArrayLike) -> np.ndarray:
        """The model at times ``t`` (s): (N, C) in the unit of the samples (needs ``coefficients``)."""
        tt = np.asarray(t, dtype=float).ravel() - self.center_s
        return _design(tt, self.frequencies_hz) @ self.coefficients

    @property
    def tonal_frequencies_hz(self) -> np.ndarray:
        """Frequencies of the tones that passed the tonal test, Hz, ascending."""
        return self.frequencies_hz[self.tonal] if self.tonal.size else np.zeros(0)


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
    center = 0.5 * float(t[0] + t[-1])
    if accepted.size == 0:
        return ToneEstimate(np.zeros(0), np.zeros((0, y.shape[1])), float(np.sqrt(np.mean(resid**2))),
                            center_s=center, coefficients=coef)
    amps = np.hypot(coef[2::2], coef[3::2])
    order = np.argsort(accepted)
    pairs = np.stack([np.r_[2 + 2 * k, 3 + 2 * k] for k in order]).ravel()
    purity, incoherence, channel_purity = tonality(t, y, accepted[order], params.purity_band_bins)
    tonal = (purity >= params.min_purity_db) & (incoherence <= params.max_incoherence)
    return ToneEstimate(accepted[order], amps[order], float(np.sqrt(np.mean(resid**2))),
                        purity, incoherence, tonal, channel_purity, center, coef[np.r_[0, 1, pairs]])


def tonality(t: ArrayLike, y: ArrayLike, frequencies_hz: ArrayLike,
             band_bins: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Tell tones from broadband disturbance: the two statistics of the tonal test.

    For each frequency f_k, with every other frequency kept in the least-squares model (constant, trend
    and a cosine/sine pair per frequency):

    - purity_k = 10 log10(P_before / P_after), the Hann-windowed power of the residual within
      ±``band_bins`` resolution bins (1/span) of f_k before and after f_k's pair is added to the model.
      A sinusoid in a smooth background explains nearly all of it (its SNR in that band); a peak of a
      random process spreads over several bins and the fitted line explains a few dB only.
    - incoherence_k = max over channels of |a₁ − a₂| / max over channels of (|a₁| + |a₂|)/2, where a₁, a₂
      are the complex amplitudes at f_k (absolute time reference) fitted on the first and the second
      half of the samples to the residual of the other frequencies: ≈ 0 for a tone, of order 1 for a
      process whose amplitude and phase wander within the window.

    Args:
        t: sample times, s, increasing, (N,).
        y: samples (N, C) or (N,).
        frequencies_hz: the frequencies to judge, Hz, (K,).
        band_bins: half-width of the purity band, resolution bins.

    Returns:
        (purity_db, incoherence, channel_purity_db): shapes (K,), (K,) and (K, C); the last is purity
        per channel (the same band powers, channel by channel).

    Raises:
        FrequencyError: shapes that do not match or fewer than 16 samples.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    freqs = np.asarray(frequencies_hz, dtype=float).ravel()
    if t.ndim != 1 or y.shape[0] != t.size:
        raise FrequencyError(f'tonality: {t.size} times for {y.shape[0]} samples')
    if t.size < 16:
        raise FrequencyError(f'tonality: at least 16 samples needed, got {t.size}')
    tt = t - 0.5 * (t[0] + t[-1])
    span = max(float(t[-1] - t[0]), 1e-9)
    resolution = 1.0 / span
    window = (0.5 - 0.5 * np.cos(2.0 * math.pi * (t - t[0]) / span))[:, None]
    _, resid_all = _fit(tt, y, freqs)
    first = tt < 0.0
    purity = np.zeros(freqs.size)
    channel_purity = np.zeros((freqs.size, y.shape[1]))
    incoherence = np.zeros(freqs.size)
    for k, f in enumerate(freqs):
        others = np.delete(freqs, k)
        _, resid_others = _fit(tt, y, others)
        grid = np.arange(f - band_bins * resolution, f + band_bins * resolution + 1e-12, 0.25 * resolution)
        kernel = np.exp(-2j * math.pi * np.outer(grid, tt))
        before = np.sum(np.abs(kernel @ (window * resid_others)) ** 2, axis=0)  # (C,)
        after = np.sum(np.abs(kernel @ (window * resid_all)) ** 2, axis=0)
        purity[k] = 10.0 * math.log10(max(float(np.sum(before)), 1e-300) / max(float(np.sum(after)), 1e-300))
        channel_purity[k] = 10.0 * np.log10(np.maximum(before, 1e-300) / np.maximum(after, 1e-300))
        halves = []
        for mask in (first, ~first):
            if np.count_nonzero(mask) < 6:
                halves = []
                break
            coef, _ = _fit(tt[mask], resid_others[mask], np.array([f]))
            halves.append(coef[2] - 1j * coef[3])
        if halves:
            a1, a2 = halves
            scale = float(np.max(0.5 * (np.abs(a1) + np.abs(a2))))
            incoherence[k] = float(np.max(np.abs(a1 - a2))) / scale if scale > 0.0 else math.inf
        else:
            incoherence[k] = math.inf
    return purity, incoherence, channel_purity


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
        self.changes = 0
        self._fitted_until: float | None = None   # the last sample time of the latest estimate, s
        self._fitted_span = 0.0                    # the span of the window it was fitted on, s
        self._changed_at: float | None = None      # a change seen then: a short window until a clean fit
        self._streak: list[tuple[float, float, int, int, int]] = []
        self._confirmed = np.zeros(0)
        self._channels = np.zeros((0, self.channels), dtype=bool)
        self.rejected = 0

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Confirmed tones, Hz, ascending (empty before the first): each the mean of its latest estimates.

        A tone is confirmed when it passed the tonal test in ``min_persistence`` estimates in a row; the
        components the latest estimate judged broadband are not in it (see :attr:`latest`).
        """
        return self._confirmed.copy()

    @property
    def channel_mask(self) -> np.ndarray:
        """Per confirmed tone (rows as :attr:`frequencies_hz`), the channels where it stands out.

        True where its purity on that channel alone reaches ``hold_purity_db`` in the latest estimate;
        shape (K, C) bool.
        A tone strong on one axis reaches the other only through the base coupling; where broadband
        motion there is as strong as that share, cancelling it costs more (the internal model's waterbed
        around the tone) than it gains.
        """
        return self._channels.copy()

    def _update_streaks(self, estimate: ToneEstimate, resolution: float) -> None:
        """Count, per tonal frequency, the estimates in a row it has passed; confirm the persistent ones.

        A streak is anchored at the mean of its latest frequencies (at most ``_ANCHOR_MEMORY``): an
        estimate continues it only within ``persistence_tolerance_bins`` resolution bins of that anchor,
        so a peak of a random process that wanders (as the peaks of a sea spectrum do from one window to
        the next) builds no streak. A confirmed tone is then held (hysteresis) while some component of
        the estimate lies within that tolerance with a purity of at least ``hold_purity_db``, tonal
        verdict or not: a tone in broadband noise fails the full test now and then, and releasing it each
        time would restart its weights. A confirmed tone missing from an estimate is not reported but
        remembered for ``hold_misses`` estimates: if it comes back meanwhile it is reported again at
        once, without a new streak. A streak whose passes all reach ``strong_purity_db`` with a quarter
        of ``max_incoherence`` (a clean tone) is confirmed after ``strong_persistence`` of them.
        """
        tolerance = self.params.persistence_tolerance_bins * resolution
        persistence = self.params.min_persistence
        # streak: (anchor, latest frequency, estimates passed, estimates missed in a row since confirmed,
        # passes in a row with purity >= strong_purity_db)
        strong_needed = self.params.strong_persistence
        streak: list[tuple[float, float, int, int, int]] = []
        index: list[int] = []  # the component of this estimate behind each streak (-1: none, held)
        used: set[int] = set()

        def confirmed(n: int, strong: int) -> bool:
            return n >= persistence or strong >= strong_needed

        for anchor, last, n, missed, strong in self._streak:
            if not confirmed(n, strong):
                continue
            near = [k for k, f in enumerate(estimate.frequencies_hz)
                    if k not in used and abs(f - anchor) < tolerance
                    and estimate.purity_db[k] >= self.params.hold_purity_db]
            if near:
                k = min(near, key=lambda i: abs(estimate.frequencies_hz[i] - anchor))
                used.add(k)
                index.append(k)
                f = float(estimate.frequencies_hz[k])
                streak.append((anchor + (f - anchor) / min(n + 1, _ANCHOR_MEMORY), f, n + 1, 0, strong))
            elif missed + 1 < self.params.hold_misses:
                index.append(-1)   # a confirmed tone missing from this estimate: kept, not reported
                streak.append((anchor, last, n, missed + 1, strong))
        for k in np.flatnonzero(estimate.tonal):
            if k in used:
                continue
            f = float(estimate.frequencies_hz[k])
            is_strong = int(estimate.purity_db[k] >= self.params.strong_purity_db
                            and estimate.incoherence[k] <= 0.25 * self.params.max_incoherence)
            index.append(int(k))
            previous = [(anchor, n, strong) for anchor, _, n, _, strong in self._streak
                        if not confirmed(n, strong) and abs(anchor - f) < tolerance]
            if previous:
                anchor, n, strong = max(previous, key=lambda item: item[1])
                strong = strong + 1 if is_strong else 0
                streak.append((anchor + (f - anchor) / min(n + 1, _ANCHOR_MEMORY), f, n + 1, 0, strong))
            else:
                streak.append((f, f, 1, 0, is_strong))
        self._streak = streak
        rows = sorted((anchor, k) for (anchor, _, n, _, strong), k in zip(streak, index)
                      if confirmed(n, strong) and k >= 0)
        self._confirmed = np.array([anchor for anchor, _ in rows])
        purity = estimate.channel_purity_db
        self._channels = np.array([purity[k] >= self.params.hold_purity_db for _, k in rows],
                                  dtype=bool).reshape(len(rows), self.channels)
        self.rejected += int(estimate.frequencies_hz.size - estimate.tonal_frequencies_hz.size)

    def _changed(self, times: np.ndarray, values: np.ndarray) -> bool:
        """``change_ratio``: the samples since the last estimate depart from its model; restart at them.

        ``times`` (N,) and ``values`` (N, channels) are the window as buffered now.
        """
        p = self.params
        model, until, span = self.latest, self._fitted_until, self._fitted_span
        if p.change_ratio <= 0.0 or model is None or until is None:
            return False
        if model.coefficients.shape[0] != 2 + 2 * model.frequencies_hz.size or not np.all(model.tonal):
            return False   # a fit with broadband components in it does not extrapolate (a sea state)
        if model.frequencies_hz.size and span < 0.5 * p.window_s:
            return False   # nor does one of a few components on a short window
        new = times > until
        if np.count_nonzero(new) < 3:
            return False
        departure = float(np.sqrt(np.mean((values[new] - model.predict(times[new])) ** 2)))
        strongest = float(np.max(model.amplitudes)) if model.amplitudes.size else 0.0
        if departure <= p.change_ratio * model.residual_rms or departure <= p.change_min_share * strongest:
            return False
        while self._t and self._t[0] <= until:
            self._t.popleft()
            self._y.popleft()
        self.changes += 1
        self._fitted_until = None
        self._changed_at = until
        return True

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """The buffered samples: times (N,), s, and values (N, channels), unit of the samples."""
        if not self._t:
            return np.zeros(0), np.zeros((0, self.channels))
        return np.fromiter(self._t, float), np.stack(self._y)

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
            self._fitted_until = None
        self._t.append(float(t))
        self._y.append(value)
        length = self.params.window_s
        if self._changed_at is not None:
            if t - self._changed_at < self.params.window_s:
                length = min(length, 2.0 * self.params.min_span_s)
            else:
                self._changed_at = None
        while self._t and self._t[0] < t - length:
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
        times, values = np.fromiter(self._t, float), np.stack(self._y)
        if self._changed(times, values):
            return False
        self.latest = estimate_tones(times, values, self.params)
        self._fitted_until = float(times[-1])
        self._fitted_span = float(times[-1] - times[0])
        if self._changed_at is not None and self.latest.tonal.size and np.all(self.latest.tonal):
            self._changed_at = None   # a clean fit of the new motion: the window grows again
        self._update_streaks(self.latest, 1.0 / max(times[-1] - times[0], 1e-9))
        self.estimates_made += 1
        return True
