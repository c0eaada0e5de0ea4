import math

import numpy as np
import pytest

from pantilt_control.frequency import (
    FrequencyError,
    FrequencyEstimator,
    FrequencyEstimatorParameters,
    estimate_tones,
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
    assert first_good <= 8.0  # within 2 s of the first estimate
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
    assert before and all(f.size == 1 and abs(f[0] - 0.5) < 1e-3 for _, f in made)


@pytest.mark.parametrize(
    'kwargs, field',
    [
        ({'window_s': 0.0}, 'window_s'),
        ({'update_interval_s': -1.0}, 'update_interval_s'),
        ({'min_span_s': 30.0}, 'min_span_s'),
        ({'min_hz': 0.0}, 'min_hz'),
        ({'max_hz': 0.05}, 'max_hz'),
        ({'max_tones': 0}, 'max_tones'),
        ({'min_amplitude': -1e-3}, 'min_amplitude'),
        ({'relative_amplitude': 1.5}, 'relative_amplitude'),
        ({'max_gap_s': 0.05}, 'max_gap_s'),
        ({'max_gap_s': math.inf}, 'max_gap_s'),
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
