"""Metrics: windowed RMS, attenuation, saturation, lost time, divergence and the scores of a record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pantilt_tools.experiment.metrics import (
    MetricsError,
    Record,
    attenuation_db,
    is_diverged,
    lost_time,
    saturation_fraction,
    score,
    window_rms,
)


@pytest.mark.parametrize(
    ('off', 'on', 'expected'),
    [
        (1.0, 0.1, 20.0),
        (1.0, 1.0, 0.0),
        (0.1, 1.0, -20.0),
        (2.0, 0.02, 40.0),
        (1.0, 0.0, math.inf),
        (0.0, 1.0, -math.inf),
    ],
)
def test_attenuation_db(off, on, expected):
    assert attenuation_db(off, on) == pytest.approx(expected)


@pytest.mark.parametrize(
    ('off', 'on'), [(math.nan, 1.0), (1.0, math.nan), (0.0, 0.0), (-1.0, 1.0), (math.inf, 1.0)]
)
def test_attenuation_undefined_is_nan(off, on):
    assert math.isnan(attenuation_db(off, on))


def test_window_rms_of_a_sine_and_its_window_edges():
    t = np.arange(0.0, 10.0, 0.001)
    x = 2.0 * np.sin(2 * np.pi * 1.0 * t)
    assert window_rms(t, x, 0.0, 10.0) == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)
    step = np.where(t < 5.0, 1.0, 3.0)
    assert window_rms(t, step, 0.0, 5.0) == pytest.approx(1.0)
    assert window_rms(t, step, 5.0, 10.0) == pytest.approx(3.0)


def test_window_rms_leaves_out_lost_samples_and_empty_windows_are_nan():
    t = np.arange(5.0)
    x = np.array([1.0, np.nan, 1.0, np.nan, 1.0])
    assert window_rms(t, x, 0.0, 5.0) == 1.0
    assert math.isnan(window_rms(t, x, 10.0, 20.0))
    assert math.isnan(window_rms(t, np.full(5, np.nan), 0.0, 5.0))


def test_saturation_fraction_counts_only_control_on_samples_at_full_scale():
    t = np.arange(10.0)
    torque = np.zeros((10, 2))
    torque[2, 0] = 5.0  # before start: not counted
    torque[6, 0] = -1.0  # at full scale
    torque[7, 0] = 0.999
    torque[8:, 1] = 0.5
    frac = saturation_fraction(t, torque, np.array([1.0, 0.5]), start=5.0)
    assert frac == pytest.approx([0.2, 0.4])
    assert np.all(saturation_fraction(t, torque, np.array([1.0, 1.0]), start=20.0) == 0.0)


def test_lost_time_and_divergence():
    assert lost_time(np.arange(5), np.array([True, False, False, True, True]), 0.1) == pytest.approx(0.2)
    assert not is_diverged(np.array([[0.1, -0.2]]))
    assert is_diverged(np.array([[0.1, -0.5]]))
    assert is_diverged(np.array([[np.nan, 0.0]]))
    assert not is_diverged(np.zeros((0, 2)))


def _record(on_amplitude: float, diverged: bool = False, end: float = 20.0) -> Record:
    t = np.arange(0.0, end, 0.01)
    amp = np.where(t < 10.0, 0.02, on_amplitude)
    truth = np.stack([amp * np.sin(2 * np.pi * 0.5 * t), 0.5 * amp * np.sin(2 * np.pi * 0.5 * t)], axis=1)
    frame_t = np.arange(0.0, end, 0.1)
    measured = np.interp(frame_t, t, truth[:, 0])[:, None] * np.array([1.0, 0.5])
    found = np.ones(frame_t.size, dtype=bool)
    found[50:53] = False
    measured[~found] = np.nan
    return Record(t, truth, frame_t, measured, found, control_on_s=10.0, diverged=diverged)


def test_score_of_a_known_record():
    s = score(_record(0.0002), (5.0, 10.0), (15.0, 20.0), 0.1, excited=(True, False))
    assert s.axes['yaw'].attenuation_db == pytest.approx(40.0, abs=1e-6)
    assert s.axes['pitch'].attenuation_db == pytest.approx(40.0, abs=1e-6)
    assert s.axes['yaw'].rms_off_deg == pytest.approx(math.degrees(0.02 / math.sqrt(2)), rel=1e-3)
    assert s.axes['yaw'].attenuation_measured_db == pytest.approx(40.0, abs=0.5)
    assert s.axes['yaw'].excited and not s.axes['pitch'].excited
    assert s.target_lost_s == pytest.approx(0.3)
    assert not s.diverged
    doc = s.to_json()
    assert doc['axes']['yaw']['attenuation_db'] == pytest.approx(40.0, abs=1e-6)


def test_a_divergent_run_is_scored_on_what_it_ran():
    s = score(_record(0.2, diverged=True, end=13.0), (5.0, 10.0), (15.0, 20.0), 0.1)
    assert s.diverged
    assert s.end_s == pytest.approx(12.99)
    assert s.axes['yaw'].attenuation_db == pytest.approx(-20.0, abs=0.05)


def test_record_refuses_mismatched_arrays():
    with pytest.raises(MetricsError):
        Record(np.arange(3.0), np.zeros((2, 2)), np.arange(2.0), np.zeros((2, 2)), np.ones(2, bool), 0.0)
    with pytest.raises(MetricsError):
        Record(np.arange(3.0), np.zeros((3, 2)), np.arange(2.0), np.zeros((3, 2)), np.ones(2, bool), 0.0)
