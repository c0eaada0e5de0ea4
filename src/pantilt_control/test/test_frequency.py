import math

import numpy as np
import pytest

from pantilt_control.frequency import (
    FrequencyError,
    FrequencyEstimator,
    FrequencyEstimatorParameters,
    estimate_tones,
    tonality,
)

DEG = math.pi / 180.0
NOISE_RAD = 6e-5  # the harness's vision noise


def tones(t, spec):
    return sum(a * np.sin(2 * math.pi * f * t + p) for a, f, p in spec)


@pytest.mark.parametrize(
    'spec',
    [
        [(2 * DEG, 0.17, 0.3)],
        [(2 * DEG, 0.93, 1.0)],
        [(2 * DEG, 0.23, 0.0), (2 * DEG, 0.71, 2.0)],
        [(2 * DEG, 0.3, 0.0), (2 * DEG, 0.5, 0.0)],
        [(2 * DEG, 0.4, 0.5), (0.5 * DEG, 0.6, 0.1)],
    ],
)
def test_known_tones_in_noise_found_within_tolerance_after_20_s(spec):
    rng = np.random.default_rng(3)
    t = 40.0 + np.arange(200) * 0.1  # 20 s at 10 Hz
    y = tones(t, spec) + rng.normal(0.0, NOISE_RAD, t.size) + 1e-3  # offset is ignored
    est = estimate_tones(t, y, FrequencyEstimatorParameters())
    expected = sorted(f for _, f, _ in spec)
    assert est.frequencies_hz.size == len(expected)
    np.testing.assert_allclose(est.frequencies_hz, expected, atol=1e-3)
    amps = [a for a, _, _ in sorted(spec, key=lambda s: s[1])]
    np.testing.assert_allclose(est.amplitudes[:, 0], amps, rtol=0.02)


def test_two_channels_share_frequencies():
    rng = np.random.default_rng(4)
    t = np.arange(200) * 0.1
    yaw = tones(t, [(2 * DEG, 0.37, 0.0)])
    pitch = tones(t, [(2 * DEG, 0.81, 1.0)])
    y = np.stack([yaw + 0.15 * pitch, pitch + 0.15 * yaw], axis=1) + rng.normal(0, NOISE_RAD, (t.size, 2))
    est = estimate_tones(t, y, FrequencyEstimatorParameters())
    np.testing.assert_allclose(est.frequencies_hz, [0.37, 0.81], atol=1e-3)
    assert est.amplitudes.shape == (2, 2)


def test_noise_only_and_weak_tones_are_not_reported():
    rng = np.random.default_rng(5)
    t = np.arange(200) * 0.1
    est = estimate_tones(t, rng.normal(0.0, NOISE_RAD, t.size), FrequencyEstimatorParameters())
    assert est.frequencies_hz.size == 0
    weak = tones(t, [(2 * DEG, 0.3, 0.0), (0.01 * 2 * DEG, 0.55, 0.0)])  # 1 % < relative_amplitude 3 %
    est = estimate_tones(t, weak + rng.normal(0.0, NOISE_RAD, t.size), FrequencyEstimatorParameters())
    np.testing.assert_allclose(est.frequencies_hz, [0.3], atol=1e-3)


def test_irregular_stamps_are_used_as_they_are():
    rng = np.random.default_rng(6)
    t = np.cumsum(rng.uniform(0.08, 0.12, 220))
    y = tones(t, [(1 * DEG, 0.62, 0.4)])
    est = estimate_tones(t, y, FrequencyEstimatorParameters())
    np.testing.assert_allclose(est.frequencies_hz, [0.62], atol=1e-4)


def test_streaming_estimator_waits_for_data_then_tracks():
    params = FrequencyEstimatorParameters(window_s=20.0, update_interval_s=1.0, min_span_s=6.0)
    est = FrequencyEstimator(params, channels=2)
    rng = np.random.default_rng(7)
    made = []
    for k in range(400):
        t = 0.1 * k
        x = tones(t, [(2 * DEG, 0.45, 0.0)])
        est.add(t, np.array([x, 0.15 * x]) + rng.normal(0, NOISE_RAD, 2))
        if est.poll(t):
            made.append((t, est.frequencies_hz))
    assert made[0][0] >= 6.0  # not before min_span_s of data
    assert 0.9 <= (made[-1][0] - made[0][0]) / (len(made) - 1) <= 1.1  # about once per update_interval_s
    first_good = next(t for t, f in made if f.size == 1 and abs(f[0] - 0.45) < 1e-3)
    # a clean tone (purity ~60 dB) is confirmed after strong_persistence passes in a row, not min_persistence
    assert first_good == made[params.strong_persistence - 1][0]
    assert all(f.size == 0 for t, f in made if t < first_good)
    assert all(f.size == 1 and abs(f[0] - 0.45) < 1e-3 for t, f in made if t >= first_good)


def test_streaming_estimator_ignores_bad_samples_and_resets():
    est = FrequencyEstimator(FrequencyEstimatorParameters(), channels=1)
    est.add(0.0, [1.0])
    est.add(math.nan, [1.0])
    est.add(1.0, [math.inf])
    est.add(0.0, [2.0])  # not after the last one
    assert len(est._t) == 1
    est.reset()
    assert len(est._t) == 0 and est.frequencies_hz.size == 0


def test_a_hole_in_the_samples_restarts_the_window_and_the_last_estimate_is_kept():
    """A 12-s hole (loss + re-lock transient): no estimate until min_span_s of fresh data."""
    params = FrequencyEstimatorParameters(window_s=20.0, update_interval_s=1.0, min_span_s=6.0, max_gap_s=1.0)
    est = FrequencyEstimator(params, channels=1)
    rng = np.random.default_rng(3)
    times = [0.1 * k for k in range(300)] + [42.0 + 0.1 * k for k in range(100)]   # 30-42 s missing
    made = []
    for t in times:
        est.add(t, [tones(t, [(2 * DEG, 0.5, 0.0)]) + rng.normal(0, NOISE_RAD)])
        if est.poll(t):
            made.append((t, est.frequencies_hz))
    assert est.restarts == 1
    before = [t for t, _ in made if t < 30.0]
    after = [t for t, _ in made if t >= 42.0]
    assert after and after[0] >= 42.0 + 6.0 - 1e-9   # refilled min_span_s first
    assert est._t[0] >= 42.0                          # nothing from before the hole
    confirmed = made[params.strong_persistence - 1:]   # the tone, once it has persisted
    assert before and all(f.size == 1 and abs(f[0] - 0.5) < 1e-3 for _, f in confirmed)


def _stream_until(params, signal, duration_s, seed=3):
    est = FrequencyEstimator(params, channels=1)
    rng = np.random.default_rng(seed)
    made = []
    for k in range(int(duration_s * 10)):
        t = 0.1 * k
        est.add(t, [signal(t) + rng.normal(0, NOISE_RAD)])
        if est.poll(t):
            made.append((t, est.frequencies_hz, est._t[0]))
    return est, made


def test_a_tone_that_stops_restarts_the_window_at_once():
    """change_ratio: the base stops at 40 s; the window restarts within one estimate, not 20 s later."""
    params = FrequencyEstimatorParameters(update_interval_s=0.5, min_span_s=3.0)

    def stopping(t):
        return tones(min(t, 40.0), [(2 * DEG, 0.5, 0.0)])

    est, made = _stream_until(params, stopping, 60.0)
    assert est.changes >= 1
    first_after = next(start for t, _, start in made if t > 40.0 and start > 35.0)
    assert first_after >= 40.0 - 0.5              # the window holds only the motion after the stop
    assert not [t for t, f, _ in made if t > 40.0 + 3.0 + 1.0 and f.size]   # nothing reported after it
    off = FrequencyEstimatorParameters(update_interval_s=0.5, min_span_s=3.0, change_ratio=0.0)
    est_off, made_off = _stream_until(off, stopping, 60.0)
    assert est_off.changes == 0
    assert all(start < 40.0 for t, _, start in made_off if t < 60.0 - 20.0 - 1.0)   # old samples kept 20 s


def test_a_tone_whose_phase_restarts_is_confirmed_again_within_seconds():
    """The base held 3 s, then the tone again from phase 0 with a 2-s ramp (a disturbance node restarted):
    the 0.5-Hz tone is reported again within 8 s of the restart; without change detection the window
    mixes the two phases and rejects the tone for longer (measured 14 s of wrong tones or none)."""
    params = FrequencyEstimatorParameters(update_interval_s=0.5, min_span_s=3.0)

    def restarted(t):
        if t < 40.0:
            return tones(t, [(2 * DEG, 0.5, 0.0)])
        if t < 43.0:
            return tones(40.0, [(2 * DEG, 0.5, 0.0)])
        ramp = min((t - 43.0) / 2.0, 1.0)
        return tones(40.0, [(2 * DEG, 0.5, 0.0)]) + ramp * tones(t - 43.0, [(2 * DEG, 0.5, 0.0)])

    def back_at(made):
        return next((t for t, f, _ in made if t > 43.0 and f.size == 1 and abs(f[0] - 0.5) < 5e-3
                     and all(g.size == 1 and abs(g[0] - 0.5) < 5e-3 for tt, g, _ in made if tt >= t)), None)

    est, made = _stream_until(params, restarted, 80.0)
    _, made_off = _stream_until(FrequencyEstimatorParameters(update_interval_s=0.5, min_span_s=3.0,
                                                                   change_ratio=0.0), restarted, 80.0)
    assert est.changes >= 2                       # the stop and the restart
    assert back_at(made) is not None and back_at(made) <= 43.0 + 8.0
    assert back_at(made_off) is None or back_at(made_off) > back_at(made) + 4.0


def test_a_tone_in_broadband_motion_restarts_nothing():
    """Fits with broadband components are not judged: a 2° tone in 1° RMS of sea, no change in 90 s."""
    for seed in (3, 5, 7, 11):
        t = np.arange(900) / RATE_HZ
        y = sea_like(90, 1 * DEG, seed)[:, 0] + 2 * DEG * np.sin(2 * math.pi * 0.45 * t + 0.7)
        est, _ = stream(y, FrequencyEstimatorParameters(update_interval_s=0.5, min_span_s=3.0))
        assert est.changes == 0, seed


@pytest.mark.parametrize(
    'kwargs, field',
    [
        ({'window_s': 0.0}, 'window_s'),
        ({'change_ratio': -1.0}, 'change_ratio'),
        ({'change_min_share': math.nan}, 'change_min_share'),
        ({'update_interval_s': -1.0}, 'update_interval_s'),
        ({'min_span_s': 30.0}, 'min_span_s'),
        ({'min_hz': 0.0}, 'min_hz'),
        ({'max_hz': 0.05}, 'max_hz'),
        ({'max_tones': 0}, 'max_tones'),
        ({'min_amplitude': -1e-3}, 'min_amplitude'),
        ({'relative_amplitude': 1.5}, 'relative_amplitude'),
        ({'max_gap_s': 0.05}, 'max_gap_s'),
        ({'max_gap_s': math.inf}, 'max_gap_s'),
        ({'min_purity_db': -1.0}, 'min_purity_db'),
        ({'purity_band_bins': 0.2}, 'purity_band_bins'),
        ({'max_incoherence': 0.0}, 'max_incoherence'),
        ({'min_persistence': 0}, 'min_persistence'),
        ({'min_persistence': 2.5}, 'min_persistence'),
        ({'persistence_tolerance_bins': 0.0}, 'persistence_tolerance_bins'),
        ({'hold_purity_db': 12.0}, 'hold_purity_db'),
        ({'hold_purity_db': -1.0}, 'hold_purity_db'),
        ({'hold_misses': 0}, 'hold_misses'),
    ],
)
def test_parameters_rejected(kwargs, field):
    with pytest.raises(FrequencyError, match=field):
        FrequencyEstimatorParameters(**kwargs)


def test_estimate_rejects_bad_input():
    p = FrequencyEstimatorParameters()
    with pytest.raises(FrequencyError, match='8 samples'):
        estimate_tones(np.arange(5.0), np.zeros(5), p)
    with pytest.raises(FrequencyError, match='times'):
        estimate_tones(np.arange(10.0), np.zeros(9), p)
    with pytest.raises(FrequencyError, match='non-finite'):
        estimate_tones(np.arange(10.0), np.r_[np.zeros(9), np.nan], p)


# -- tones against broadband disturbance -----------------------------------------------------------------
RATE_HZ = 10.0


def sea_like(duration_s, rms_rad, seed, channels=1):
    """Broadband base motion of the sea-state scenario (JONSWAP-like, peak 0.3 Hz, 48 random-phase lines
    in 0.15–0.8 Hz: unresolved in a 20-s window), one independent realisation per channel."""
    from stewart_disturbance.waveforms import BaseMotion

    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    out = []
    for c in range(channels):
        motion = BaseMotion.from_config({'yaw': [{
            'kind': 'sea', 'rms_deg': math.degrees(rms_rad), 'peak_frequency_hz': 0.3, 'gamma': 3.3,
            'n_tones': 48, 'f_min_hz': 0.15, 'f_max_hz': 0.8}], 'ramp_s': 0.0, 'seed': seed + 100 * c})
        out.append([motion.sample(tk).value[5] for tk in t])
    return np.array(out).T


def stream(samples, params=None):
    """Feed samples (10 per second) to an estimator; the confirmed frequencies after every estimate."""
    samples = samples.reshape(samples.shape[0], -1)
    est = FrequencyEstimator(params, channels=samples.shape[1])
    made = []
    for k, y in enumerate(samples):
        t = k / RATE_HZ
        est.add(t, y)
        if est.poll(t):
            made.append((t, est.frequencies_hz, est.channel_mask))
    return est, made


def wideband(duration_s, rms_rad, seed):
    """Gaussian noise through a resonator at 0.3 Hz of quality factor 1 (about 0.3 Hz wide), scaled to
    ``rms_rad``: a continuous spectrum, wider than a few resolution bins of a 20-s window."""
    from scipy.signal import iirpeak, lfilter

    rng = np.random.default_rng(seed)
    b, a = iirpeak(0.3, 1.0, fs=RATE_HZ)
    x = lfilter(b, a, rng.normal(size=int(duration_s * RATE_HZ) + 500))[500:]
    return (x * rms_rad / np.sqrt(np.mean(x**2)))[:, None]


@pytest.mark.parametrize('seed', [0, 2])
@pytest.mark.parametrize('kind', ['wideband', 'white'])
def test_broadband_input_places_no_tones(kind, seed):
    """1° RMS of broadband motion, 90 s: the fit finds peaks, the tonal test rejects every one."""
    rng = np.random.default_rng(seed)
    n = int(90 * RATE_HZ)
    y = wideband(90, 1 * DEG, seed) if kind == 'wideband' else rng.normal(0, 1 * DEG, (n, 1))
    est, made = stream(y)
    assert len(made) > 80
    assert all(f.size == 0 for _, f, _ in made)
    assert est.rejected > 0            # components were fitted and judged broadband


@pytest.mark.parametrize('seed', [7, 11])
def test_tone_buried_in_broadband_noise_is_found(seed):
    """A 2° tone at 0.45 Hz in 1° RMS of the sea-like process (tone-to-broadband power ratio 2 deg² over
    1 deg², +3 dB; the broadband process has its peak at 0.3 Hz, 0.15 Hz away): confirmed, at 0.45 Hz within
    3 mHz, in at least 40 % of the estimates from 30 s on (measured: 77 % and 48 % for seeds 7 and 11; the
    misses are the 10 estimates of the first streak and stretches where a sea line within 0.05 Hz merges
    with the tone in the fit), and nothing else is reported."""
    t = np.arange(int(90 * RATE_HZ)) / RATE_HZ
    y = sea_like(90, 1 * DEG, seed)[:, 0] + 2 * DEG * np.sin(2 * math.pi * 0.45 * t + 0.7)
    _, made = stream(y)
    late = [f for tt, f, _ in made if tt >= 30.0]
    found = [f for f in late if f.size >= 1 and np.min(np.abs(f - 0.45)) < 3e-3]
    assert len(found) >= 0.4 * len(late)
    assert all(np.all(np.abs(f - 0.45) < 3e-3) for f in late if f.size)   # nothing but the tone


def test_channel_mask_marks_the_channels_where_the_tone_stands_out():
    """A 2° tone at 0.45 Hz on channel 0; channel 1 carries 15 % of it (the base coupling) when quiet, or
    only broadband motion (1° RMS, :func:`wideband`) when noisy: confirmed on both channels, or on
    channel 0 only."""
    t = np.arange(int(60 * RATE_HZ)) / RATE_HZ
    tone = 2 * DEG * np.sin(2 * math.pi * 0.45 * t)
    rng = np.random.default_rng(4)
    quiet = np.stack([tone, 0.15 * tone], axis=1) + rng.normal(0, NOISE_RAD, (t.size, 2))
    noisy = np.stack([tone, wideband(60, 1 * DEG, 5)[:, 0]], axis=1) + rng.normal(0, NOISE_RAD, (t.size, 2))
    for samples, mask in ((quiet, [True, True]), (noisy, [True, False])):
        est, _ = stream(samples)
        np.testing.assert_allclose(est.frequencies_hz, [0.45], atol=2e-3)
        assert est.channel_mask.tolist() == [mask]


@pytest.mark.parametrize(
    'make, tonal',
    [
        (lambda t, rng: 2 * DEG * np.sin(2 * math.pi * 0.4 * t) + rng.normal(0, NOISE_RAD, t.size), True),
        (lambda t, rng: 2 * DEG * np.sin(2 * math.pi * 0.4 * t) + rng.normal(0, 1 * DEG, t.size), True),
        (lambda t, rng: sea_like(20, 1 * DEG, 3)[:, 0], False),
    ],
)
def test_tonality_statistics(make, tonal):
    """A tone (SNR 64 dB or 0 dB per sample) explains its band and keeps its phase across the halves of
    the window; the peak of a broadband process does neither."""
    t = np.arange(200) / RATE_HZ
    y = make(t, np.random.default_rng(8))
    fitted = estimate_tones(t, y, FrequencyEstimatorParameters()).frequencies_hz[:1]
    f = np.array([0.4]) if tonal else fitted
    purity, incoherence, per_channel = tonality(t, y, f)
    assert per_channel.shape == (1, 1)
    if tonal:
        assert purity[0] >= 10.0 and incoherence[0] <= 0.4
    else:
        assert purity[0] < 10.0 or incoherence[0] > 0.4


def test_tonality_rejects_bad_input():
    with pytest.raises(FrequencyError, match='16 samples'):
        tonality(np.arange(10.0), np.zeros(10), [0.2])
    with pytest.raises(FrequencyError, match='times'):
        tonality(np.arange(20.0), np.zeros(19), [0.2])
