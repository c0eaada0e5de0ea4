import math

import numpy as np
import pytest

from pantilt_control.asc import (
    ASC_PRESETS,
    AdaptiveSlidingController,
    AscError,
    AscParameters,
    DacModulator,
    SlidingPath,
    control_law,
    internal_model_poles,
    preset,
    saturation,
    sliding_surface,
    update_mass,
    update_weights,
)

SQRT2 = math.sqrt(2.0)


def hand_params(**changes):
    """Plain eq. 17 law, fixed 3-term basis at 0.25 Hz, no D/A modulator: easy to work by hand."""
    base = dict(
        sliding_lambda=0.5, eta=0.2, phi=0.1, m_hat0=(1000.0, 2000.0), m_lower=(100.0, 200.0),
        q_inv=2.0, rho_inv=(1e6, 1e6), basis='fixed', n_terms=3, fundamental_hz=0.25,
        regressor='plain', adapt_mass=True, dac_bits=0, constant_q_ratio=1.0, lost_hold_hz=0.0,
        inner_feedforward=False,
    )
    base.update(changes)
    return AscParameters(**base)


# -- the laws, one step by hand ------------------------------------------------------------------------
def test_sliding_surface_eq6():
    np.testing.assert_allclose(sliding_surface([0.01, -0.02], [0.1, 0.3], 0.5), [0.105, 0.29])


def test_saturation_is_the_boundary_layer():
    np.testing.assert_allclose(saturation([-3.0, -0.5, 0.0, 0.25, 7.0]), [-1.0, -0.5, 0.0, 0.25, 1.0])


@pytest.mark.parametrize(
    's, rate, d_hat, expected_accel',
    [
        # inside the layer: −d̂ − λx̃' − η·s/φ  with λ = 0.5, η = 0.2, φ = 0.1
        (0.05, 0.02, 0.1, -0.1 - 0.01 - 0.2 * 0.5),
        # outside the layer: sat = ±1
        (0.3, -0.04, -0.2, 0.2 + 0.02 - 0.2),
        (-1.0, 0.0, 0.0, 0.2),
    ],
)
def test_control_law_eq9(s, rate, d_hat, expected_accel):
    p = hand_params()
    two = np.ones(2)
    u = control_law(s * two, rate * two, d_hat * two, np.array([1000.0, 2000.0]), p)
    np.testing.assert_allclose(u, [expected_accel / 1000.0, expected_accel / 2000.0])


def test_control_law_robust_term_eq22_and_reference():
    p = hand_params(delta=0.05)
    u = control_law(np.array([0.01, -0.01]), np.zeros(2), np.zeros(2), np.array([1.0, 1.0]), p, [0.3, 0.3])
    # 0.3 − η·s/φ − δ·sgn(s)
    np.testing.assert_allclose(u, [0.3 - 0.02 - 0.05, 0.3 + 0.02 + 0.05])


def test_update_weights_eq17_and_sigma_modification_eq24():
    w = np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    z = np.array([[1.0, SQRT2, 0.0], [1.0, SQRT2, 0.0]])
    new = update_weights(w, z, np.array([0.1, -0.2]), dt=0.1, q_inv=2.0, sigma_w=0.5)
    expected = w + 0.1 * (2.0 * z * np.array([[0.1], [-0.2]]) - 0.5 * w)
    np.testing.assert_allclose(new, expected)
    np.testing.assert_allclose(new[0], [1.0 + 0.1 * (0.2 - 0.5), 0.1 * 0.2 * SQRT2, 2.0 - 0.1])


@pytest.mark.parametrize(
    'm, s, u, sigma_m, expected',
    [
        (600.0, 0.1, 2.0, 0.0, 600.0 + 0.1 * 1e3 * 0.2),  # eq. 16 step above the bound
        (600.0, -0.1, 20.0, 0.0, 500.0),  # a step that would cross the bound stops on it
        (500.0, -0.1, 2.0, 0.0, 500.0),  # at the bound with s·u ≤ 0: frozen (eq. 18, third case)
        (500.0, 0.0, 2.0, 0.0, 500.0),
        (500.0, 0.1, 2.0, 0.0, 500.0 + 0.1 * 1e3 * 0.2),  # at the bound with s·u > 0: moves up
        (520.0, 0.0, 0.0, 1.0, 500.0),  # σ-modification (eq. 25) pulling below the bound: held on it
        (1000.0, 0.0, 0.0, 0.1, 1000.0 - 0.1 * 0.1 * 1000.0),
    ],
)
def test_update_mass_projection_eq18_25(m, s, u, sigma_m, expected):
    new = update_mass(np.array([m]), np.array([s]), np.array([u]), 0.1, np.array([1e3]), sigma_m,
                      np.array([500.0]))
    np.testing.assert_allclose(new, [expected])
    assert new[0] >= 500.0


def test_projection_keeps_m_hat_above_bound_over_many_steps():
    rng = np.random.default_rng(0)
    m = np.array([600.0, 600.0])
    for _ in range(2000):
        m = update_mass(m, rng.normal(0, 1, 2), rng.normal(-1, 1, 2), 0.1, np.array([50.0, 50.0]), 0.01,
                        np.array([500.0, 550.0]))
        assert np.all(m >= [500.0, 550.0])


# -- the controller, sample by sample ------------------------------------------------------------------
def test_controller_three_samples_by_hand():
    p = hand_params()
    c = AdaptiveSlidingController(p)
    lam, eta, phi = 0.5, 0.2, 0.1
    m = np.array([1000.0, 2000.0])
    e0, e1, e2 = np.array([0.01, -0.02]), np.array([0.012, -0.018]), np.array([0.013, -0.017])

    u0 = c.update(0.0, e0, np.zeros(2), True)  # first sample: no rate, no adaptation
    s0 = lam * e0
    np.testing.assert_allclose(u0, -eta * np.clip(s0 / phi, -1, 1) / m)
    np.testing.assert_allclose(c.w_hat, 0.0)
    np.testing.assert_allclose(c.inner_command(0.05, np.zeros(2), np.zeros(2)), u0)

    u1 = c.update(0.1, e1, np.zeros(2), True)
    rate1 = (e1 - e0) / 0.1
    s1 = rate1 + lam * e1
    u1_hand = (-lam * rate1 - eta * np.clip(s1 / phi, -1, 1)) / m
    np.testing.assert_allclose(c.estimates['s'], s1)
    np.testing.assert_allclose(u1, u1_hand)
    z1 = np.array([1.0, SQRT2 * math.cos(2 * math.pi * 0.025), SQRT2 * math.sin(2 * math.pi * 0.025)])
    w1 = 0.1 * 2.0 * np.outer(s1, z1)
    m1 = m + 0.1 * 1e6 * s1 * u1_hand
    np.testing.assert_allclose(c.w_hat, w1)
    np.testing.assert_allclose(c.m_hat, m1)

    c.update(0.2, e2, np.zeros(2), True)
    z2 = np.array([1.0, SQRT2 * math.cos(2 * math.pi * 0.05), SQRT2 * math.sin(2 * math.pi * 0.05)])
    d2 = w1 @ z2
    rate2 = (e2 - e1) / 0.1
    s2 = rate2 + lam * e2
    np.testing.assert_allclose(c.estimates['d_hat'], d2)
    np.testing.assert_allclose(c.estimates['u'], (-d2 - lam * rate2 - eta * np.clip(s2 / phi, -1, 1)) / m1)
    assert set(c.estimates) == {'m_hat', 'd_hat', 's', 'u'}


def _lose_and_relock(params):
    """Five found samples, a lost one and a NaN one, then the re-lock sample; returns (c, ŵ, m̂, x̃, u)."""
    c = AdaptiveSlidingController(params)
    for k in range(5):
        c.update(0.1 * k, np.array([0.01 * k, -0.01 * k]), np.zeros(2), True)
    w, m = c.w_hat.copy(), c.m_hat.copy()
    assert np.any(w != 0.0)
    np.testing.assert_array_equal(c.update(0.5, np.array([0.1, 0.1]), np.zeros(2), False), [0.0, 0.0])
    np.testing.assert_array_equal(c.inner_command(0.55, np.zeros(2), np.zeros(2)), [0.0, 0.0])
    nan = np.array([math.nan, math.nan])
    np.testing.assert_array_equal(c.update(0.6, nan, np.zeros(2), True), [0.0, 0.0])
    np.testing.assert_array_equal(c.w_hat, w)
    np.testing.assert_array_equal(c.m_hat, m)
    assert c.lost_samples == 2
    e = np.array([0.02, -0.01])
    u = c.update(0.7, e, np.zeros(2), True)
    return c, w, m, e, u


def test_lost_target_zero_torque_then_relock_with_recovery_gains_and_frozen_adaptation():
    p = hand_params(relock_lambda=2.0, relock_eta=0.3, relock_settle_rad=1e-3, relock_settle_samples=2,
                    relock_settle_ratio=0.0, relock_timeout_s=5.0)
    c, w, m, e, u = _lose_and_relock(p)
    # re-lock: the finite difference restarts (x̃' = 0) and the recovery gains λ_r = 2, η_r = 0.3 act
    assert c.relocking and c.relocks == 1
    d_hat = c.estimates['d_hat']
    np.testing.assert_allclose(c.estimates['s'], 2.0 * e)
    np.testing.assert_allclose(u, (-d_hat - 0.3 * np.clip(2.0 * e / 0.1, -1, 1)) / m)
    # adaptation stays frozen while the error is outside the settle bound ...
    c.update(0.8, e, np.zeros(2), True)
    rate = np.zeros(2)
    np.testing.assert_allclose(c.estimates['s'], rate + 2.0 * e)
    np.testing.assert_array_equal(c.w_hat, w)
    np.testing.assert_array_equal(c.m_hat, m)
    # ... and ends after two samples in a row within it; the sample after that adapts, with λ again
    small = np.array([5e-4, -5e-4])
    c.update(0.9, small, np.zeros(2), True)
    assert c.relocking
    c.update(1.0, small, np.zeros(2), True)
    assert not c.relocking
    np.testing.assert_array_equal(c.w_hat, w)
    c.update(1.1, small, np.zeros(2), True)
    np.testing.assert_allclose(c.estimates['s'], 0.5 * small)
    assert np.any(c.w_hat != w) and np.any(c.m_hat != m)


def test_lost_target_holds_the_joints_where_the_target_was_centred():
    """lost_hold_hz: a PD loop on the joint angle at q_k − x̃_k of the last found sample, divided by m̂."""
    c = AdaptiveSlidingController(hand_params(lost_hold_hz=2.0, model_damping=0.5))
    for k in range(5):
        c.update(0.1 * k, np.array([0.01 * k, -0.01 * k]), np.array([0.1, 0.2]), True)
    m = c.m_hat.copy()
    # lost: no joint state yet in the hold, so zero at once; then the PD torque at every joint state
    np.testing.assert_array_equal(c.update(0.5, np.full(2, math.nan), np.array([0.12, 0.18]), False), [0, 0])
    omega = 2.0 * math.pi * 2.0
    kp, kd = omega**2, 1.4 * omega - 0.5
    target = np.array([0.1 - 0.04, 0.2 + 0.04])
    q, qd = np.array([0.11, 0.19]), np.array([0.3, -0.2])
    u = c.inner_command(0.505, q, qd)
    np.testing.assert_allclose(u, (kp * (target - q) - kd * qd) / m)
    np.testing.assert_allclose(c.estimates['u'], [0.0, 0.0])
    # a second lost frame keeps the same reference and returns the torque of the last joint state
    np.testing.assert_allclose(c.update(0.6, np.full(2, math.nan), q, False), u)
    np.testing.assert_allclose(c.inner_command(0.61, target, np.zeros(2)), [0.0, 0.0], atol=1e-12)
    # re-lock: the law's own torque again, the hold gone
    u_law = c.update(0.7, np.array([0.01, 0.0]), target, True)
    np.testing.assert_allclose(c.inner_command(0.705, q, qd), u_law)


def test_lost_target_hold_is_clipped_to_the_torque_the_rig_can_give():
    c = AdaptiveSlidingController(hand_params(lost_hold_hz=5.0, torque_limit=(0.001, 0.002)))
    c.update(0.0, np.array([0.3, -0.3]), np.zeros(2), True)
    c.update(0.1, np.full(2, math.nan), np.zeros(2), False)
    u = c.inner_command(0.105, np.zeros(2), np.zeros(2))
    # the acceleration clip is the smaller of m̂·limit over both axes (1.0 and 4.0 rad/s² here)
    accel = min(1000.0 * 0.001, 2000.0 * 0.002)
    np.testing.assert_allclose(u, [-accel / 1000.0, accel / 2000.0])


def test_lost_target_before_any_found_sample_holds_the_joint_where_it_is():
    c = AdaptiveSlidingController(hand_params(lost_hold_hz=2.0))
    c.update(0.0, np.full(2, math.nan), np.array([0.05, -0.02]), False)
    here = c.inner_command(0.005, np.array([0.05, -0.02]), np.zeros(2))
    np.testing.assert_allclose(here, [0, 0], atol=1e-12)
    assert np.all(c.inner_command(0.01, np.array([0.06, -0.03]), np.zeros(2)) * [1, -1] < 0)


def test_paper_preset_puts_out_zero_torque_while_lost():
    assert ASC_PRESETS['paper'].lost_hold_hz == 0.0 and ASC_PRESETS['default'].lost_hold_hz > 0.0
    c = AdaptiveSlidingController(ASC_PRESETS['paper'].replace(dac_bits=0))
    c.update(0.0, np.array([0.01, 0.01]), np.zeros(2), True)
    np.testing.assert_array_equal(c.update(0.1, np.full(2, math.nan), np.zeros(2), False), [0, 0])
    np.testing.assert_array_equal(c.inner_command(0.105, np.array([0.1, 0.1]), np.ones(2)), [0, 0])


def test_relock_ends_at_the_timeout_when_the_error_does_not_settle():
    p = hand_params(relock_settle_rad=1e-6, relock_settle_ratio=0.0, relock_timeout_s=0.3)
    c, w, _, e, _ = _lose_and_relock(p)
    for k, t in enumerate((0.8, 0.9, 1.0)):
        assert c.relocking, k
        c.update(t, e, np.zeros(2), True)
    assert not c.relocking
    np.testing.assert_array_equal(c.w_hat, w)
    c.update(1.1, e, np.zeros(2), True)
    assert np.any(c.w_hat != w)


def test_relock_bound_follows_the_pre_loss_error_level():
    """A loss before ŵ has converged: the transient ends once back at ratio × the pre-loss RMS."""
    p = hand_params(relock_settle_rad=1e-6, relock_settle_ratio=2.0, relock_settle_samples=2,
                    relock_level_tau_s=1e-3, relock_timeout_s=100.0)
    c, *_ = _lose_and_relock(p)   # last found sample before the loss: |x̃| = 0.04 → bound 0.08
    for t, level, relocking_after in ((0.8, 0.09, True), (0.9, 0.07, True), (1.0, 0.07, False)):
        c.update(t, np.array([level, -level]), np.zeros(2), True)
        assert c.relocking is relocking_after, t


def test_relock_phase_off_restores_the_plain_restart():
    c, w, m, e, u = _lose_and_relock(hand_params(relock_timeout_s=0.0))
    assert not c.relocking and c.relocks == 0
    np.testing.assert_allclose(c.estimates['s'], 0.5 * e)
    np.testing.assert_allclose(u, (-c.estimates['d_hat'] - 0.2 * np.clip(0.5 * e / 0.1, -1, 1)) / m)
    np.testing.assert_array_equal(c.w_hat, w)
    c.update(0.8, e, np.zeros(2), True)
    assert np.any(c.w_hat != w)  # adapts again from the next sample


def test_a_gap_in_the_stamps_is_not_differenced_nor_adapted_across():
    p = hand_params(relock_timeout_s=0.0)
    c = AdaptiveSlidingController(p)
    for k in range(5):
        c.update(0.1 * k, np.array([0.01 * k, -0.01 * k]), np.zeros(2), True)
    w, period = c.w_hat.copy(), c._period_estimate
    e = np.array([0.3, -0.3])
    c.update(0.4 + 3.5, e, np.zeros(2), True)   # 35 frames later (stale vision)
    np.testing.assert_allclose(c.estimates['s'], 0.5 * e)   # x̃' = 0: no difference over 3.5 s
    np.testing.assert_array_equal(c.w_hat, w)
    assert c._period_estimate == period
    with_relock = AdaptiveSlidingController(hand_params())
    for k in range(5):
        with_relock.update(0.1 * k, np.array([0.01 * k, -0.01 * k]), np.zeros(2), True)
    with_relock.update(3.9, e, np.zeros(2), True)
    assert with_relock.relocking


def test_repeated_or_old_stamp_keeps_the_command():
    c = AdaptiveSlidingController(hand_params())
    u0 = c.update(1.0, np.array([0.01, 0.0]), np.zeros(2), True)
    np.testing.assert_array_equal(c.update(1.0, np.array([0.5, 0.5]), np.zeros(2), True), u0)
    np.testing.assert_array_equal(c.update(0.9, np.array([0.5, 0.5]), np.zeros(2), True), u0)


def test_reset_restores_initial_state():
    c = AdaptiveSlidingController(hand_params())
    for k in range(4):
        c.update(0.1 * k, np.array([0.01, 0.02 * k]), np.zeros(2), True)
    c.reset()
    np.testing.assert_array_equal(c.w_hat, 0.0)
    np.testing.assert_array_equal(c.m_hat, [1000.0, 2000.0])
    np.testing.assert_array_equal(c.inner_command(0.0, np.zeros(2), np.zeros(2)), [0.0, 0.0])


def test_weights_converge_on_a_known_disturbance_in_an_ideal_plant():
    """Eq. 13 in the ideal loop: x'' = m·u + d with d in the basis; ŵ → w (plain eq. 17 law)."""
    f0 = 0.5
    w_true = np.array([[0.3, 0.2, -0.1], [-0.1, 0.05, 0.25]])
    p = hand_params(sliding_lambda=1.0, eta=1.0, phi=0.1, m_hat0=(2.0, 3.0), m_lower=(1.0, 1.0),
                    fundamental_hz=f0, q_inv=20.0, adapt_mass=False)
    c = AdaptiveSlidingController(p)
    m = np.array([2.0, 3.0])
    dt = 2e-3
    x = np.array([0.01, -0.02])
    v = np.zeros(2)
    for k in range(6000):
        t = k * dt
        u = c.update(t, x, np.zeros(2), True)
        tm = t + 0.5 * dt
        z = np.array([1.0, SQRT2 * math.cos(2 * math.pi * f0 * tm), SQRT2 * math.sin(2 * math.pi * f0 * tm)])
        a = m * u + w_true @ z
        x = x + v * dt + 0.5 * a * dt**2
        v = v + a * dt
    np.testing.assert_allclose(c.w_hat, w_true, atol=0.01)
    assert np.max(np.abs(x)) < 1e-3


# -- D/A modulator ---------------------------------------------------------------------------------------
def test_dac_modulator_averages_to_u_on_the_grid():
    mod = DacModulator(12, [0.01, 0.001])
    u = np.array([1.2345e-4, -3.21e-6])
    outs = np.array([mod.step(0.01 * k, u, u, periodic=True) for k in range(1000)])
    codes = outs / mod.lsb
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    assert np.all(np.abs(outs - u) <= mod.lsb * 1.5)
    np.testing.assert_allclose(outs.mean(axis=0), u, atol=float(np.max(mod.lsb)) / 500)


def test_dac_modulator_same_instant_calls_in_either_order():
    u_old, u_new = np.array([3.3e-5, 0.0]), np.array([-7.7e-5, 0.0])
    results = []
    for order in ('update_first', 'joint_first'):
        mod = DacModulator(12, [0.01, 0.001])
        for k in range(50):
            mod.step(0.01 * k, u_old, u_old, periodic=True)
        if order == 'update_first':
            mod.step(0.5, u_old, u_new, periodic=False)
            out = mod.step(0.5, u_new, u_new, periodic=True)
        else:
            mod.step(0.5, u_old, u_old, periodic=True)
            out = mod.step(0.5, u_old, u_new, periodic=False)
        results.append(out)
    np.testing.assert_allclose(results[0], results[1])


def test_update_without_vision_latency_does_not_credit_a_hold_ahead_of_the_joint_states():
    """The node may run a frame at its capture instant (no delay): the output stays the code of u."""
    c = AdaptiveSlidingController(preset('default'))
    for k in range(1, 6):
        t = 0.1 * k
        for i in range(10):
            c.inner_command(t - 0.1 + 0.01 * (i + 1), np.zeros(2), np.zeros(2))
        out = c.update(t, np.array([0.01, 0.01]), np.zeros(2), True)
        lsb = c._modulator.lsb
        assert np.all(np.abs(out - c._u) <= 2.0 * lsb), k
    np.testing.assert_allclose(c.inner_command(0.51, np.zeros(2), np.zeros(2)), out)


# -- the sampled-loop model --------------------------------------------------------------------------------
def test_path_model_reduces_to_eq13_in_the_continuous_limit():
    p = AscParameters(sliding_lambda=1.0, eta=0.5, phi=0.1, loop_delay_frames=0.0, model_damping=0.0,
                      model_actuator_lag_s=0.0)
    f = np.array([0.0, 0.3, 1.0])
    expected = 1.0 / (2j * math.pi * f + 5.0)
    np.testing.assert_allclose(SlidingPath.build(p, 1e-4).response(f), expected, rtol=2e-3)


def test_paper_gains_are_unstable_at_10_hz_with_one_frame_delay_and_defaults_are_not():
    assert SlidingPath.build(ASC_PRESETS['paper'], 0.1).spectral_radius > 1.0
    for ratio in (0.5, 1.0, 2.0):
        assert SlidingPath.build(ASC_PRESETS['default'], 0.1, ratio).stable
        for tones in ([0.3], [0.5], [0.6], [0.3, 0.5], [0.4, 0.6], [0.23, 0.71]):
            poles = internal_model_poles(ASC_PRESETS['default'], 0.1, tones, ratio)
            assert np.max(np.abs(poles)) < 1.0, (ratio, tones)


# -- parameters --
@pytest.mark.parametrize(
    'changes, field',
    [
        ({'sliding_lambda': 0.0}, 'sliding_lambda'),
        ({'eta': -1.0}, 'eta'),
        ({'phi': math.nan}, 'phi'),
        ({'q_inv': 0.0}, 'q_inv'),
        ({'delta': -0.1}, 'delta'),
        ({'sigma_w': math.inf}, 'sigma_w'),
        ({'derivative_tau_s': -0.01}, 'derivative_tau_s'),
        ({'m_hat0': (0.0, 1.0)}, 'm_hat0'),
        ({'m_hat0': (1.0, 2.0, 3.0)}, 'm_hat0'),
        ({'m_lower': (5000.0, 100.0)}, 'm_lower'),
        ({'rho_inv': (1.0, -1.0)}, 'rho_inv'),
        ({'basis': 'wavelet'}, 'basis'),
        ({'regressor': 'magic'}, 'regressor'),
        ({'n_terms': 14}, 'n_terms'),
        ({'tone_slots': 0}, 'tone_slots'),
        ({'adapt_mass': 1}, 'adapt_mass'),
        ({'dac_bits': 40}, 'dac_bits'),
        ({'torque_limit': (-1.0, 0.0)}, 'torque_limit'),
        ({'freq_max_hz': 0.01}, 'max_hz'),
        ({'freq_max_gap_s': 0.05}, 'max_gap_s'),
        ({'relock_lambda': 0.0}, 'relock_lambda'),
        ({'relock_eta': -1.0}, 'relock_eta'),
        ({'relock_settle_rad': -1e-3}, 'relock_settle_rad'),
        ({'relock_settle_ratio': math.nan}, 'relock_settle_ratio'),
        ({'relock_level_tau_s': 0.0}, 'relock_level_tau_s'),
        ({'relock_settle_samples': 0}, 'relock_settle_samples'),
        ({'relock_timeout_s': -1.0}, 'relock_timeout_s'),
        ({'gap_frames': 1.0}, 'gap_frames'),
        ({'constant_q_ratio': 0.0}, 'constant_q_ratio'),
        ({'constant_q_ratio': 25.0}, 'constant_q_ratio'),
        ({'freq_min_persistence': 0}, 'freq_min_persistence'),
        ({'freq_min_purity_db': -3.0}, 'min_purity_db'),
        ({'freq_max_incoherence': 0.0}, 'max_incoherence'),
    ],
)
def test_parameters_rejected_with_field_name(changes, field):
    with pytest.raises(AscError, match=field):
        AscParameters(**changes)


def test_presets_and_overrides():
    assert set(ASC_PRESETS) >= {'paper', 'default'}
    paper = ASC_PRESETS['paper']
    values = (paper.phi, paper.eta, paper.sliding_lambda, paper.n_terms, paper.fundamental_hz)
    assert values == (0.1, 10.0, 0.1, 15, 0.1)
    assert paper.regressor == 'plain' and paper.basis == 'fixed'
    assert preset('default', eta=0.3).eta == 0.3
    with pytest.raises(AscError, match='unknown ASC preset'):
        preset('nope')
    with pytest.raises(AscError, match='unknown ASC parameter'):
        preset('default', gain=1.0)


# -- closed loop through the in-process harness (reference rig, 10 frames/s, one-frame delay) --
def _closed_loop(params, tones_hz, on_s=40.0):
    from pantilt_tools.experiment.harness import LoopConfig, simulate
    from pantilt_tools.experiment.metrics import attenuation_db, window_rms
    from stewart_disturbance.waveforms import BaseMotion

    motion = BaseMotion.from_config(
        {'ramp_s': 2.0, 'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': f} for f in tones_hz]}
    )
    config = LoopConfig(off_s=10.0, on_s=on_s, render=False, seed=2)
    controller = AdaptiveSlidingController(params)
    trace = simulate(config, motion, controller)
    end = config.duration_s
    off = window_rms(trace.t, trace.camera_angle[:, 0], 0.0, 10.0)
    on = window_rms(trace.t, trace.camera_angle[:, 0], end - 10.0, end)
    return trace, controller, attenuation_db(off, on)


def test_closed_loop_default_attenuates_an_off_grid_tone_on_the_reference_rig():
    trace, controller, att = _closed_loop(ASC_PRESETS['default'], [0.43])
    assert not trace.diverged
    np.testing.assert_allclose(controller.frequencies_hz, [0.43], atol=2e-3)
    assert att >= 35.0


def test_closed_loop_paper_preset_diverges_at_10_hz():
    trace, _, _ = _closed_loop(ASC_PRESETS['paper'], [0.5], on_s=5.0)
    assert trace.diverged and trace.diverged_at_s < 10.0 + 2.0


def test_closed_loop_relocks_within_seconds_after_a_two_second_occlusion():
    """Yaw 0.5 Hz, converged, target hidden 50-52 s: the joints held meanwhile, or coasting at zero torque."""
    from pantilt_tools.experiment.harness import LoopConfig, simulate
    from stewart_disturbance.waveforms import BaseMotion

    motion = BaseMotion.from_config({'ramp_s': 2.0, 'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': 0.5}]})
    config = LoopConfig(off_s=10.0, on_s=60.0, render=False, seed=2, occlusions=((50.0, 52.0),))
    peaks = {}
    for hold_hz in (3.2, 0.0):
        trace = simulate(config, motion, AdaptiveSlidingController(preset('default', lost_hold_hz=hold_hz)))
        yaw = np.degrees(np.abs(trace.camera_angle[:, 0]))
        assert not trace.diverged
        assert np.max(yaw[(trace.t >= 45.0) & (trace.t < 50.0)]) < 0.05     # converged before it
        assert np.max(yaw[trace.t >= 52.0 + 8.0]) < 0.05                    # back within 8 s of re-lock
        peaks[hold_hz] = (np.max(yaw[(trace.t >= 50.0) & (trace.t < 52.0)]),
                          np.max(yaw[(trace.t >= 52.0 + 4.0) & (trace.t < 60.0)]))
    # held: the camera moves with the base (2°, and the coupling), not the degrees a coasting joint goes
    assert peaks[3.2][0] < 3.0 < 6.0 < peaks[0.0][0]
    # and the re-lock transient is smaller: most of the way back within 4 s (0.14° held, 0.34° coasting)
    assert peaks[3.2][1] < 0.2 < peaks[0.0][1]


def _sea_state_run(params):
    from pantilt_tools.experiment.harness import LoopConfig, simulate
    from pantilt_tools.experiment.metrics import attenuation_db, window_rms
    from stewart_disturbance.waveforms import BaseMotion

    sea = {'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.3, 'gamma': 3.3, 'n_tones': 48,
           'f_min_hz': 0.15, 'f_max_hz': 0.8}
    motion = BaseMotion.from_config({'yaw': [sea], 'pitch': [sea], 'ramp_s': 2.0, 'seed': 7})
    config = LoopConfig(off_s=30.0, on_s=60.0, render=False, seed=7)
    controller = AdaptiveSlidingController(params)
    placed = []
    estimator = controller._estimator
    if estimator is not None:
        poll = estimator.poll

        def watched(t):
            made = poll(t)
            if made:
                placed.append(controller.frequencies_hz.size)
            return made

        estimator.poll = watched
    trace = simulate(config, motion, controller)
    end = config.duration_s
    att = [attenuation_db(window_rms(trace.t, trace.camera_angle[:, k], 0.0, 30.0),
                          window_rms(trace.t, trace.camera_angle[:, k], end - 30.0, end)) for k in range(2)]
    return controller, placed, np.array(att)


@pytest.mark.long   # two 120 s runs in-process, 17 s: make test-long (make test's 10-minute budget)
def test_closed_loop_sea_state_places_no_tones_and_does_no_worse_than_its_feedback():
    """Broadband base motion (the sea-state scenario's spectrum, seed 7): every component the estimator
    fits is judged broadband, no basis pair is ever placed, and the ASC attenuates within 0.6 dB of its
    own feedback with ŵ frozen (measured +2.7 / +3.2 dB against +3.1 / +3.6 dB; the difference is the
    constant term's integral action). Before the tonal test: −4.8 / −2.5 dB."""
    controller, placed, att = _sea_state_run(ASC_PRESETS['default'])
    assert len(placed) > 40 and max(placed) == 0
    assert controller._estimator.rejected > 0
    _, _, frozen = _sea_state_run(ASC_PRESETS['default'].replace(adapt_weights=False))
    assert np.all(att > 0.0)
    assert np.all(att >= frozen - 0.6)


def test_warm_start_places_a_pair_at_the_weights_the_law_converges_to():
    """Yaw 0.6 Hz: the warm-started pair's weights at placement are within 5 % of where ŵ ends 40 s later."""
    params = ASC_PRESETS['default'].replace(warm_start=True)
    controller = AdaptiveSlidingController(params)
    placed = {}
    after_update = controller.after_update

    def spy():
        after_update()
        if controller.frequencies_hz.size and not placed:
            placed['w'] = controller.w_hat[0, 1:3].copy()
    controller.after_update = spy
    from pantilt_tools.experiment.harness import LoopConfig, simulate
    from stewart_disturbance.waveforms import BaseMotion

    motion = BaseMotion.from_config({'ramp_s': 2.0, 'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': 0.6}]})
    simulate(LoopConfig(off_s=10.0, on_s=50.0, render=False, seed=2), motion, controller)
    end = controller.w_hat[0, 1:3]
    assert np.linalg.norm(end) > 0.1
    assert np.linalg.norm(placed['w'] - end) < 0.05 * np.linalg.norm(end)
    assert not ASC_PRESETS['default'].warm_start


@pytest.mark.parametrize('window', [0.0, -1.0, math.nan])
def test_warm_start_window_must_be_positive(window):
    with pytest.raises(AscError, match='warm_start_window_s'):
        AscParameters(warm_start_window_s=window)


# -- inner_feedforward: the d̂ term between two samples ------------------------------------------------
def test_inner_feedforward_follows_the_basis_between_samples_on_by_default_not_in_the_paper_preset():
    def run(**changes):
        c = AdaptiveSlidingController(hand_params(loop_delay_frames=1.0, **changes))
        for k, e in enumerate(([0.01, -0.02], [0.012, -0.018], [0.013, -0.017])):
            c.update(0.1 * k, np.array(e), np.zeros(2), True)
        return c

    held = run(inner_feedforward=False)
    assert AscParameters().inner_feedforward and not ASC_PRESETS['paper'].inner_feedforward
    np.testing.assert_allclose(held.inner_command(0.25, np.zeros(2), np.zeros(2)), held.estimates['u'])
    c = run(inner_feedforward=True)
    u_k, d_k, w, m = c.estimates['u'], c.estimates['d_hat'], c.w_hat.copy(), c.m_hat.copy()
    np.testing.assert_allclose(c.estimates['u'], held.estimates['u'])   # the sample's own torque: the same
    for t in (0.2, 0.25, 0.29):
        # the sample of stamp 0.2 is applied at 0.2 + D (D = one frame): the basis runs at t - D
        phase = 2 * math.pi * 0.25 * (t - 0.1)
        z = np.array([1.0, SQRT2 * math.cos(phase), SQRT2 * math.sin(phase)])
        expected = u_k - (w @ z - d_k) / m
        np.testing.assert_allclose(c.inner_command(t, np.zeros(2), np.zeros(2)), expected, rtol=1e-9)
    assert np.all(np.abs(c.inner_command(0.29, np.zeros(2), np.zeros(2)) - u_k) > 0.0)
    c.update(0.3, np.array([np.nan, np.nan]), np.zeros(2), False)         # lost: zero torque, no feedforward
    np.testing.assert_allclose(c.inner_command(0.35, np.zeros(2), np.zeros(2)), 0.0)


def test_inner_feedforward_with_the_adaptive_basis_reads_it_ahead_without_advancing_it():
    c = AdaptiveSlidingController(AscParameters(inner_feedforward=True, dac_bits=0))
    assert c._adaptive is not None
    c._adaptive.set_slot(0, 0.5)
    c.update(0.0, np.array([0.01, 0.0]), np.zeros(2), True)
    c.update(0.1, np.array([0.012, 0.0]), np.zeros(2), True)
    phases = c._adaptive.pair_phases().copy()
    c.inner_command(0.25, np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(c._adaptive.pair_phases(), phases)
