"""Waveforms: analytic values, derivatives against finite differences, ramps, configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_disturbance.waveforms import (
    AXES,
    BaseMotion,
    Chirp,
    Envelope,
    MotionSample,
    Replay,
    SeaState,
    Tone,
    WaveformError,
)

YAW, PITCH = AXES.index('yaw'), AXES.index('pitch')


def finite_difference(motion: BaseMotion, t: np.ndarray, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of value (→ rate) and of rate (→ accel) at times t."""
    plus, minus = motion.sample(t + h), motion.sample(t - h)
    return (plus.value - minus.value) / (2 * h), (plus.rate - minus.rate) / (2 * h)


def assert_derivatives(motion: BaseMotion, t: np.ndarray, rtol: float = 1e-6) -> None:
    s = motion.sample(t)
    d_value, d_rate = finite_difference(motion, t)
    scale_r = max(1e-12, float(np.max(np.abs(s.rate))))
    scale_a = max(1e-12, float(np.max(np.abs(s.accel))))
    assert np.max(np.abs(d_value - s.rate)) <= rtol * scale_r
    assert np.max(np.abs(d_rate - s.accel)) <= rtol * scale_a


@pytest.mark.parametrize(('amp_deg', 'freq', 'phase_deg', 't'), [
    (2.0, 0.3, 0.0, 0.0),
    (2.0, 0.3, 0.0, 1.7),
    (2.0, 0.5, 30.0, 2.2),
    (4.0, 0.6, -90.0, 10.05),
    (1.0, 0.0, 90.0, 3.0),          # a constant offset
])
def test_single_tone_matches_analytic_values(amp_deg, freq, phase_deg, t):
    motion = BaseMotion.from_config(
        {'yaw': [{'amplitude_deg': amp_deg, 'frequency_hz': freq, 'phase_deg': phase_deg}]})
    a, w, ph = math.radians(amp_deg), 2 * math.pi * freq, math.radians(phase_deg)
    s = motion.sample(t)
    assert s.value[YAW] == pytest.approx(a * math.sin(w * t + ph), abs=1e-15)
    assert s.rate[YAW] == pytest.approx(a * w * math.cos(w * t + ph), abs=1e-15)
    assert s.accel[YAW] == pytest.approx(-a * w * w * math.sin(w * t + ph), abs=1e-15)
    others = [i for i in range(6) if i != YAW]
    assert not np.any(s.value[others]) and not np.any(s.rate[others]) and not np.any(s.accel[others])


def test_two_tones_sum_on_one_axis_and_axes_stay_apart():
    motion = BaseMotion.from_config({
        'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.3}, {'amplitude_deg': 2, 'frequency_hz': 0.5}],
        'pitch': [{'amplitude_deg': 1, 'frequency_hz': 0.6}],
        'z': [{'amplitude_m': 0.01, 'frequency_hz': 0.2}],
    })
    t = 4.321
    a = math.radians(2)
    yaw = a * math.sin(2 * math.pi * 0.3 * t) + a * math.sin(2 * math.pi * 0.5 * t)
    s = motion.sample(t)
    assert s.value[YAW] == pytest.approx(yaw, rel=1e-12)
    assert s.value[PITCH] == pytest.approx(math.radians(1) * math.sin(2 * math.pi * 0.6 * t), rel=1e-12)
    assert s.value[AXES.index('z')] == pytest.approx(0.01 * math.sin(2 * math.pi * 0.2 * t), rel=1e-12)


def test_vectorised_sample_equals_scalar_samples():
    motion = BaseMotion.from_config({
        'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.4}, {'kind': 'chirp', 'amplitude_deg': 1,
                                                             'f0_hz': 0.1, 'f1_hz': 1.0, 'duration_s': 5}],
        'pitch': [{'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.3, 'n_tones': 16}],
        'ramp_in_s': 1.0, 'ramp_out_s': 1.0, 'stop_s': 8.0})
    t = np.linspace(-1.0, 9.0, 57)
    vec = motion.sample(t)
    assert vec.value.shape == vec.rate.shape == vec.accel.shape == (6, t.size)
    for k, tk in enumerate(t):
        one = motion.sample(float(tk))
        assert one.value.shape == (6,)
        np.testing.assert_allclose(vec.value[:, k], one.value, atol=1e-15)
        np.testing.assert_allclose(vec.rate[:, k], one.rate, atol=1e-14)
        np.testing.assert_allclose(vec.accel[:, k], one.accel, atol=1e-13)


@pytest.mark.parametrize(('name', 'cfg', 'times'), [
    ('tones with ramps', {'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.3},
                                  {'amplitude_deg': 2, 'frequency_hz': 0.5, 'phase_deg': 40}],
                          'pitch': [{'amplitude_deg': 2, 'frequency_hz': 0.6}],
                          'ramp_in_s': 2.0, 'ramp_out_s': 1.5, 'stop_s': 9.0}, np.linspace(0.05, 8.95, 41)),
    ('linear chirp', {'yaw': [{'kind': 'chirp', 'amplitude_deg': 2, 'f0_hz': 0.1, 'f1_hz': 2.0,
                               'duration_s': 10.0, 'phase_deg': 15}]}, np.linspace(0.1, 9.9, 37)),
    ('log chirp', {'pitch': [{'kind': 'chirp', 'amplitude_deg': 2, 'f0_hz': 0.1, 'f1_hz': 2.0,
                              'duration_s': 10.0, 'method': 'log'}]}, np.linspace(0.1, 9.9, 37)),
    ('chirp after its sweep', {'yaw': [{'kind': 'chirp', 'amplitude_deg': 2, 'f0_hz': 0.2, 'f1_hz': 0.8,
                                        'duration_s': 3.0}]}, np.linspace(3.1, 9.0, 17)),
    ('sea state', {'yaw': [{'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.3, 'gamma': 3.3}],
                   'ramp_s': 3.0}, np.linspace(0.05, 30.0, 41)),
    ('translations', {'x': [{'amplitude_m': 0.01, 'frequency_hz': 0.5}],
                      'z': [{'kind': 'chirp', 'amplitude_m': 0.005, 'f0_hz': 0.2, 'f1_hz': 1.0,
                             'duration_s': 5}],
                      'ramp_s': 1.0}, np.linspace(0.05, 4.9, 23)),
])
def test_rate_and_accel_match_finite_differences(name, cfg, times):
    assert_derivatives(BaseMotion.from_config(cfg), times)


def test_linear_chirp_phase_is_the_integral_of_its_frequency():
    c = Chirp(amplitude=1.0, start_frequency=0.2, stop_frequency=1.2, duration=5.0)
    tau = np.array([0.0, 1.0, 2.5, 5.0, 6.0])
    v, r, _ = c.evaluate(tau)
    k = (1.2 - 0.2) / 5.0
    phase = 2 * np.pi * (0.2 * np.minimum(tau, 5) + 0.5 * k * np.minimum(tau, 5) ** 2)
    phase[-1] += 2 * np.pi * 1.2 * 1.0                      # one more second at f1
    np.testing.assert_allclose(v, np.sin(phase), atol=1e-12)
    inst_f = 0.2 + k * np.minimum(tau, 5.0)
    np.testing.assert_allclose(r, 2 * np.pi * inst_f * np.cos(phase), atol=1e-12)


def test_log_chirp_frequency_law():
    c = Chirp(1.0, 0.1, 1.0, 10.0, 'log')
    _, r, _ = c.evaluate(np.array([5.0]))
    v_phase = np.arcsin(np.clip(c.evaluate(np.array([5.0]))[0], -1, 1))
    # |rate| = 2π f(τ) |cos φ| with f(5 s) = 0.1 · 10^0.5
    assert abs(r[0]) == pytest.approx(2 * np.pi * 0.1 * 10**0.5 * abs(np.cos(v_phase[0])), rel=1e-9)


@pytest.mark.parametrize(('ramp_in', 'ramp_out', 'stop'),
                         [(2.0, 2.0, 10.0), (0.5, 3.0, 6.0), (1.0, 0.0, 5.0)])
def test_envelope_is_c2_and_zero_outside(ramp_in, ramp_out, stop):
    env = Envelope(start=1.0, ramp_in=ramp_in, ramp_out=ramp_out, stop=stop)
    assert env.evaluate(0.999) == (0.0, 0.0, 0.0)
    assert env.evaluate(stop) == (0.0, 0.0, 0.0)
    assert env.evaluate(1.0 + ramp_in + 1e-9)[0] == pytest.approx(1.0)
    # continuity of e, e', e'' across the ramp ends (a C² joint)
    for joint in (1.0, 1.0 + ramp_in) + ((stop - ramp_out, stop) if ramp_out else ()):
        before, after = env.evaluate(joint - 1e-7), env.evaluate(joint + 1e-7)
        assert before[0] == pytest.approx(after[0], abs=1e-6)
        assert before[1] == pytest.approx(after[1], abs=1e-5)
        assert before[2] == pytest.approx(after[2], abs=1e-4 / max(ramp_in, 1e-3) ** 2 + 1e-3)
    t = np.linspace(0.0, stop + 1.0, 301)
    e, de, dde = env.evaluate_array(t)
    scalar = np.array([env.evaluate(float(x)) for x in t]).T
    np.testing.assert_allclose(np.stack([e, de, dde]), scalar, atol=1e-12)
    assert np.all((e >= 0.0) & (e <= 1.0))


def test_ramped_motion_starts_and_ends_at_rest():
    motion = BaseMotion.from_config({'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.6, 'phase_deg': 90}],
                                     'ramp_s': 2.0, 'stop_s': 12.0})
    for t in (-1.0, 0.0, 12.0, 20.0):
        s = motion.sample(t)
        assert not np.any(s.value) and not np.any(s.rate) and not np.any(s.accel)
    near = motion.sample(1e-3)
    assert abs(near.value[YAW]) < 1e-9 and abs(near.rate[YAW]) < 1e-5
    mid = motion.sample(5.0)
    assert mid.value[YAW] == pytest.approx(math.radians(2) * math.cos(2 * math.pi * 0.6 * 5.0), rel=1e-12)
    assert motion.finished(12.0) and not motion.finished(11.99)


@pytest.mark.parametrize('t_stop', [1.0, 5.0, 30.0])
def test_stopped_at_ramps_out_from_the_request(t_stop):
    motion = BaseMotion.from_config({'pitch': [{'amplitude_deg': 2, 'frequency_hz': 0.5}],
                                     'ramp_in_s': 2.0, 'ramp_out_s': 1.5})
    stopped = motion.stopped_at(t_stop)
    assert stopped.stop == pytest.approx(t_stop + 1.5)
    before = np.linspace(0.0, t_stop, 50)
    np.testing.assert_array_equal(stopped.sample(before).value, motion.sample(before).value)
    after = stopped.sample(np.array([t_stop + 1.5, t_stop + 3.0]))
    assert not np.any(after.value) and not np.any(after.rate)
    assert_derivatives(stopped, np.linspace(t_stop + 0.01, t_stop + 1.49, 11))
    assert motion.stop == math.inf                      # the original is unchanged


def test_sea_state_rms_seed_and_band():
    sea = SeaState(rms=math.radians(1.5), peak_frequency=0.3, gamma=3.3, n_tones=128, seed=7)
    tones = sea.tones()
    amps = np.array([t.amplitude for t in tones])
    freqs = np.array([t.frequency for t in tones])
    assert math.sqrt(0.5 * np.sum(amps**2)) == pytest.approx(math.radians(1.5), rel=1e-12)
    assert np.all((freqs >= 0.15) & (freqs <= 0.9))
    assert abs(freqs[np.argmax(amps)] - 0.3) < 0.03        # the largest tone sits at the peak
    assert tones == SeaState(math.radians(1.5), 0.3, 3.3, 128, seed=7).tones()
    assert tones != SeaState(math.radians(1.5), 0.3, 3.3, 128, seed=8).tones()
    # time-domain RMS over a long window approaches the design value
    motion = BaseMotion({'yaw': [sea]})
    y = motion.sample(np.arange(0.0, 2000.0, 0.05)).value[YAW]
    assert float(np.sqrt(np.mean(y**2))) == pytest.approx(math.radians(1.5), rel=0.1)


def test_sea_axes_get_independent_seeds_from_config():
    motion = BaseMotion.from_config({
        'yaw': [{'kind': 'sea', 'rms_deg': 1, 'peak_frequency_hz': 0.3}],
        'pitch': [{'kind': 'sea', 'rms_deg': 1, 'peak_frequency_hz': 0.3}]})
    s = motion.sample(np.linspace(0, 20, 200))
    assert not np.allclose(s.value[YAW], s.value[PITCH])


def test_replay_interpolates_the_samples_with_smooth_derivatives(tmp_path):
    t = np.linspace(0.0, 10.0, 101)
    deg = 2.0 * np.sin(2 * np.pi * 0.3 * t)
    path = tmp_path / 'traj.csv'
    path.write_text('t,yaw,pitch\n' + ''.join(f'{a:.6f},{b:.9f},{0.5 * b:.9f}\n' for a, b in zip(t, deg)))
    motion = BaseMotion.from_config({'yaw': [{'kind': 'replay', 'file': 'traj.csv'}],
                                     'pitch': {'kind': 'replay', 'file': str(path), 'column': 'pitch',
                                               'unit': 'deg'}}, base_dir=tmp_path)
    s = motion.sample(t[5:-5])
    np.testing.assert_allclose(s.value[YAW], np.radians(deg[5:-5]), atol=1e-9)
    np.testing.assert_allclose(s.value[PITCH], 0.5 * np.radians(deg[5:-5]), atol=1e-9)
    mid = np.linspace(1.0, 9.0, 33)
    exact_rate = np.radians(2.0 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * mid))
    np.testing.assert_allclose(motion.sample(mid).rate[YAW], exact_rate, atol=2e-4)
    assert_derivatives(motion, np.linspace(0.37, 9.61, 19), rtol=1e-5)
    end = motion.sample(np.array([11.0, 50.0]))                  # held end value, at rest
    np.testing.assert_allclose(end.value[YAW], math.radians(deg[-1]), atol=1e-12)
    assert not np.any(end.rate) and not np.any(end.accel)


@pytest.mark.parametrize(('content', 'match'), [
    ('t,roll\n0,1\n1,2\n2,3\n3,4\n', "no column 'yaw'"),
    ('t,yaw\n0,1\n1,2\n', 'at least 4 samples'),
    ('t,yaw\n0,1\n1,2\n1,3\n2,4\n', 'strictly increasing'),
    ('t,yaw\n0,1\n1,x\n2,3\n3,4\n', 'non-numeric'),
])
def test_replay_refuses_bad_files(tmp_path, content, match):
    (tmp_path / 'bad.csv').write_text(content)
    with pytest.raises(WaveformError, match=match):
        BaseMotion.from_config({'yaw': [{'kind': 'replay', 'file': str(tmp_path / 'bad.csv')}]})


def test_scenario_disturbance_section_is_accepted():
    motion = BaseMotion.from_config({'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': 0.3, 'phase_deg': 0}],
                                     'pitch': []})
    assert motion.sample(1.0).value[YAW] == pytest.approx(math.radians(2) * math.sin(2 * math.pi * 0.3))
    assert not np.any(motion.sample(1.0).value[PITCH])
    empty = BaseMotion.from_config({})
    assert isinstance(empty.sample(3.0), MotionSample) and not np.any(empty.sample(3.0).value)
    assert not np.any(BaseMotion.from_config(None).sample(np.arange(3.0)).value)


@pytest.mark.parametrize(('cfg', 'match'), [
    ({'yaww': []}, "unknown key 'yaww'"),
    ({'ramp': 2}, "unknown key 'ramp'"),
    ({'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.3, 'phase': 0}]}, r"yaw\[0\]: unknown key 'phase'"),
    ({'yaw': [{'amplitude_m': 0.01, 'frequency_hz': 0.3}]}, "unknown key 'amplitude_m'"),
    ({'x': [{'amplitude_deg': 1, 'frequency_hz': 0.3}]}, "unknown key 'amplitude_deg'"),
    ({'yaw': [{'amplitude_deg': 2}]}, 'missing frequency_hz'),
    ({'yaw': [{'frequency_hz': 0.3}]}, 'missing amplitude_deg or amplitude_rad'),
    ({'yaw': [{'amplitude_deg': 2, 'amplitude_rad': 0.1, 'frequency_hz': 0.3}]}, 'not both'),
    ({'yaw': [{'amplitude_deg': 2, 'frequency_hz': -0.3}]}, 'frequency'),
    ({'yaw': [{'amplitude_deg': float('nan'), 'frequency_hz': 0.3}]}, 'finite'),
    ({'yaw': [{'amplitude_deg': '2x', 'frequency_hz': 0.3}]}, 'expected a number'),
    ({'yaw': [{'kind': 'wave'}]}, "unknown kind 'wave'"),
    ({'yaw': [{'kind': 'chirp', 'amplitude_deg': 2, 'f0_hz': 0, 'f1_hz': 1, 'duration_s': 5,
               'method': 'log'}]}, 'log chirp'),
    ({'yaw': [{'kind': 'chirp', 'amplitude_deg': 2, 'f0_hz': 0.1, 'f1_hz': 1, 'duration_s': 5,
               'method': 'cubic'}]}, 'method'),
    ({'yaw': [{'kind': 'sea', 'rms_deg': 1, 'peak_frequency_hz': 0.3, 'n_tones': 2.5}]}, 'n_tones'),
    ({'yaw': [{'kind': 'sea', 'rms_deg': 0, 'peak_frequency_hz': 0.3}]}, 'rms'),
    ({'yaw': [{'kind': 'replay'}]}, 'missing file'),
    ({'yaw': 'sin'}, 'expected a list'),
    ({'ramp_in_s': -1}, 'ramp_in_s'),
    ({'start_s': 5, 'stop_s': 2}, 'before start_s'),
])
def test_invalid_configs_are_refused_naming_the_key(cfg, match):
    with pytest.raises(ValueError, match=match):
        BaseMotion.from_config(cfg)


@pytest.mark.parametrize(('factory', 'match'), [
    (lambda: Tone(1.0, -1.0), 'frequency'),
    (lambda: Tone(math.inf, 1.0), 'amplitude'),
    (lambda: Chirp(1.0, 0.1, 1.0, 0.0), 'duration'),
    (lambda: SeaState(1.0, 0.3, gamma=0.5), 'gamma'),
    (lambda: SeaState(1.0, 0.3, min_frequency=1.0, max_frequency=0.5), 'f_min < f_max'),
    (lambda: Replay(np.arange(5.0), np.arange(4.0)), '5 times but 4 values'),
    (lambda: Envelope(ramp_out=-0.1), 'ramp_out_s'),
    (lambda: BaseMotion({'yawn': [Tone(1.0, 1.0)]}), "unknown axis 'yawn'"),
    (lambda: BaseMotion({'yaw': [object()]}), 'not a waveform component'),
])
def test_component_validation(factory, match):
    with pytest.raises(WaveformError, match=match):
        factory()


def test_start_delay_shifts_the_local_time():
    base = BaseMotion.from_config({'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.5}]})
    delayed = BaseMotion.from_config({'yaw': [{'amplitude_deg': 2, 'frequency_hz': 0.5}], 'start_s': 3.0})
    assert not np.any(delayed.sample(2.9).value)
    np.testing.assert_allclose(delayed.sample(4.2).value, base.sample(1.2).value, atol=1e-15)
