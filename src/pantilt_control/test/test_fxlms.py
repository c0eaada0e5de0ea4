"""Feedback FxLMS (eqs. 26–27): convergence on a known secondary path, divergence with a wrong-sign model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pantilt_control.fxlms import AVC_PRESETS, AvcError, AvcParameters, FeedbackAvc, avc_preset
from pantilt_control.sysid import ArxModel

RATE = 10.0
#: a known secondary path: two frames of delay, a low-pass IIR, unit DC gain
S_TRUE = ArxModel(RATE, a=(-0.3,), b=(0.5, 0.2), delay=2)


class IdealLoop:
    """e(n) = d(n) + (S·u)(n), with u = the AVC's joint-angle reference (estimates['u'])."""

    def __init__(self, true_path: ArxModel) -> None:
        self.a = np.asarray(true_path.a)
        self.b = np.asarray(true_path.b)
        self.delay = true_path.delay
        self.u = np.zeros(self.delay + len(self.b) + 1)
        self.y = np.zeros(len(self.a))

    def output(self) -> float:
        y = float(self.b @ self.u[self.delay - 1:self.delay - 1 + len(self.b)]) - float(self.a @ self.y)
        self.y = np.roll(self.y, 1)
        self.y[0] = y
        return y

    def push(self, u: float) -> None:
        self.u = np.roll(self.u, 1)
        self.u[0] = u


def run(avc: FeedbackAvc, d: np.ndarray, found: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run the loop on the disturbance d (n, 2); returns the errors and the references u."""
    loops = [IdealLoop(S_TRUE), IdealLoop(S_TRUE)]
    errors, refs = np.zeros_like(d), np.zeros_like(d)
    q = np.zeros(2)
    avc.inner_command(0.0, q, q)
    for n in range(len(d)):
        e = np.array([d[n, k] + loops[k].output() for k in range(2)])
        ok = True if found is None else bool(found[n])
        avc.update(n / RATE, e if ok else np.full(2, np.nan), q, ok)
        u = avc.estimates['u']
        for k in range(2):
            loops[k].push(u[k])
        errors[n], refs[n] = e, u
    return errors, refs


def tones(n: int, freqs: tuple[float, ...], amplitude: float = 0.035) -> np.ndarray:
    t = np.arange(n) / RATE
    x = sum(amplitude * np.sin(2 * np.pi * f * t + i) for i, f in enumerate(freqs))
    return np.column_stack([x, 0.5 * x])


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


@pytest.mark.parametrize('freqs', [(0.3,), (0.6,), (0.1,), (1.0,), (0.3, 0.5), (0.4, 0.6)])
def test_nlms_converges_on_a_known_secondary_path(freqs: tuple[float, ...]) -> None:
    avc = FeedbackAvc(AvcParameters(), S_TRUE)
    d = tones(1200, freqs)
    e, _ = run(avc, d)
    for k in range(2):
        attenuation = 20 * math.log10(rms(d[-300:, k]) / rms(e[-300:, k]))
        assert attenuation > 40.0, (freqs, k, attenuation)
    assert not avc.diverged


def test_update_direction_is_descent() -> None:
    """One update with a positive error and a positive filtered reference lowers the weights (−μ·x̄·e)."""
    avc = FeedbackAvc(AvcParameters(taps=1, tap_spacing=1), ArxModel(RATE, a=(), b=(1.0,), delay=1))
    q = np.zeros(2)
    avc.inner_command(0.0, q, q)
    for n in range(avc._axes[0].warmup + 1):   # warm-up: histories filled, no adaptation yet
        avc.update(n / RATE, np.array([1.0, 1.0]) * 1e-2, q, True)
    assert np.all(avc.weights < 0.0)


def test_wrong_sign_model_diverges_and_is_detected_and_clipped() -> None:
    wrong = ArxModel(RATE, a=S_TRUE.a, b=tuple(-v for v in S_TRUE.b), delay=S_TRUE.delay)
    params = AvcParameters(command_limit_rad=0.1)
    avc = FeedbackAvc(params, wrong)
    d = tones(1200, (0.3,))
    _, u = run(avc, d)
    assert avc.diverged
    assert any(avc.divergence_reasons)
    assert np.max(np.abs(u)) <= params.command_limit_rad + 1e-12
    assert np.all(avc.weights == 0.0)                  # reset on divergence …
    assert avc.estimates['diverged'].max() == 1.0
    w_before = avc.weights.copy()
    run(avc, d[:50])
    np.testing.assert_array_equal(avc.weights, w_before)   # … and adaptation stays frozen
    avc.reset()
    assert not avc.diverged


def test_target_loss_holds_the_joint_angle_and_freezes_adaptation() -> None:
    avc = FeedbackAvc(AvcParameters(), S_TRUE)
    d = tones(600, (0.3,))
    found = np.ones(600, dtype=bool)
    found[400:450] = False
    q = np.array([0.01, -0.02])
    loops_w = []
    avc.inner_command(0.0, q, np.zeros(2))
    for n in range(600):
        ok = bool(found[n])
        avc.update(n / RATE, d[n] if ok else np.full(2, np.nan), q, ok)
        if not ok:
            np.testing.assert_allclose(avc.estimates['u'], q)   # the inner loop holds the joint angle
            loops_w.append(avc.weights.copy())
    for w in loops_w[1:]:
        np.testing.assert_array_equal(w, loops_w[0])          # frozen while lost
    assert avc.lost_frames == 50


def test_relock_reconverges_after_loss() -> None:
    avc = FeedbackAvc(AvcParameters(), S_TRUE)
    d = tones(1500, (0.5,))
    found = np.ones(1500, dtype=bool)
    found[600:650] = False
    e, _ = run(avc, d, found)
    assert 20 * math.log10(rms(d[-300:, 0]) / rms(e[-300:, 0])) > 40.0


def test_paper_preset_is_plain_lms_with_the_papers_rate() -> None:
    p = AVC_PRESETS['paper']
    assert (p.algorithm, p.step_size, p.leakage) == ('lms', 1e-4, 0.0)
    avc = FeedbackAvc(p, S_TRUE)
    d = tones(900, (0.3,))
    e, _ = run(avc, d)
    # μ = 1e-4 1/rad² with errors of a few 10 mrad: practically no adaptation in 90 s
    assert 20 * math.log10(rms(d[-300:, 0]) / rms(e[-300:, 0])) < 1.0
    assert not avc.diverged


def test_tap_spacing_default_is_one_tap_per_tenth_of_a_second() -> None:
    assert FeedbackAvc(AvcParameters(), S_TRUE).tap_spacing == 1
    fast = ArxModel(100.0, a=(-0.3,), b=(0.5, 0.2), delay=2)
    assert FeedbackAvc(AvcParameters(), fast).tap_spacing == 10
    assert FeedbackAvc(AvcParameters(tap_spacing=3), fast).tap_spacing == 3


def test_inner_command_is_the_pd_loop_torque() -> None:
    avc = FeedbackAvc(AvcParameters(), S_TRUE)
    q, qd = np.array([0.01, 0.0]), np.array([0.0, 0.1])
    torque = avc.inner_command(0.0, q, qd)
    p = avc.inner.params
    alpha = avc.inner.params.acceleration_matrix @ torque
    np.testing.assert_allclose(alpha, [-p.kp * 0.01, -p.kd * 0.1], rtol=1e-9)


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'algorithm': 'rls'}, 'algorithm'),
    ({'reference': 'other'}, 'reference'),
    ({'taps': 0}, 'taps'),
    ({'tap_spacing': -1}, 'tap_spacing'),
    ({'step_size': -1.0}, 'step_size'),
    ({'step_size': 2.0}, 'NLMS needs'),
    ({'leakage': 1.0}, 'leakage'),
    ({'command_limit_rad': 0.0}, 'command_limit_rad'),
    ({'divergence_ratio': math.nan}, 'divergence_ratio'),
    ({'saturation_frames': 0}, 'saturation_frames'),
])
def test_parameter_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(AvcError, match=match):
        AvcParameters(**kwargs)


def test_model_checks() -> None:
    with pytest.raises(AvcError, match='delay'):
        FeedbackAvc(None, ArxModel(RATE, a=(), b=(1.0,), delay=0))
    with pytest.raises(AvcError, match='unstable'):
        FeedbackAvc(None, ArxModel(RATE, a=(-1.5,), b=(1.0,), delay=1))
    with pytest.raises(AvcError, match='different sample rates'):
        FeedbackAvc(None, [S_TRUE, ArxModel(20.0, a=(), b=(1.0,), delay=1)])
    with pytest.raises(AvcError, match='preset'):
        avc_preset('fast')
    assert avc_preset('default', taps=8).taps == 8
