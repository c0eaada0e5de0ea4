"""Inner position loop: step response on the rig, the P-only loop's instability, hold, ramps, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pantilt_control.inner_loop import InnerLoopError, InnerLoopParameters, InnerPositionLoop
from pantilt_hw.plant import PanTiltPlant, RigParameters

JS = 0.01   # joint-state period, s


def step_response(params: InnerLoopParameters, step: np.ndarray, seconds: float = 2.0,
                  rig: RigParameters | None = None) -> np.ndarray:
    plant = PanTiltPlant(rig or RigParameters())
    loop = InnerPositionLoop(params)
    loop.set_reference(step)
    out = []
    for i in range(int(seconds / JS)):
        q, qd = plant.measure_joints()
        plant.set_torque_command(loop.command(q, qd, i * JS))
        plant.advance(JS)
        out.append(plant.joint_angle)
    return np.asarray(out)


@pytest.mark.parametrize('gain', [0.5, 1.0, 2.0])
def test_pd_step_settles_without_much_overshoot(gain: float) -> None:
    """The default PD loop tracks a 0.02 rad step on both axes, also with the true m off by 0.5–2×."""
    rig = RigParameters(m=(2132.0 * gain, 79100.0 * gain))
    step = np.array([0.02, -0.02])
    q = step_response(InnerLoopParameters(), step, rig=rig)
    np.testing.assert_allclose(q[-1], step, atol=2e-4)
    overshoot = np.max(np.abs(q), axis=0) / 0.02 - 1.0
    assert np.all(overshoot < 0.25), overshoot   # 5 % at the nominal gain, 22 % at half of it
    settled = np.all(np.abs(q - step) < 0.02 * 0.05, axis=1)
    first = int(np.argmax([np.all(settled[i:]) for i in range(len(settled))]))
    assert first * JS < 0.8


def test_proportional_loop_alone_is_unstable_when_sampled() -> None:
    """P only (K_d = 0) at the same K_p: the friction's damping is lost to the sampling and the lag."""
    q = step_response(InnerLoopParameters(kd=0.0), np.array([0.001, 0.001]), seconds=6.0)
    early = np.max(np.abs(q[:100, 0] - 0.001))
    late = np.max(np.abs(q[-100:, 0] - 0.001))
    assert late > 2.0 * early


def test_hold_keeps_the_given_joint_angle() -> None:
    loop = InnerPositionLoop()
    loop.set_reference(np.array([0.05, 0.05]))
    held = loop.hold(np.array([0.01, -0.03]))
    np.testing.assert_allclose(held, [0.01, -0.03])
    assert loop.holding
    torque = loop.command(np.array([0.01, -0.03]), np.zeros(2), 0.0)
    np.testing.assert_allclose(torque, 0.0, atol=1e-15)
    np.testing.assert_allclose(loop.hold(), [0.01, -0.03])  # already holding: keeps what it holds
    loop.set_reference(np.array([0.05, 0.05]))
    loop.command(np.array([0.02, 0.0]), np.zeros(2), 0.01)
    np.testing.assert_allclose(loop.hold(), [0.02, 0.0])   # default: the last joint angle measured


def test_linear_interpolation_ramps_over_the_frame_period() -> None:
    loop = InnerPositionLoop(InnerLoopParameters(interpolation='linear'))
    q = np.zeros(2)
    loop.command(q, q, 0.0)
    loop.command(q, q, 0.01)
    loop.set_reference(np.array([0.1, -0.1]), frame_period=0.1)
    seen = []
    for i in range(2, 15):
        loop.command(q, q, i * JS)
        seen.append(loop.reference_at(i * JS)[0])
    np.testing.assert_allclose(seen[:11], np.linspace(0.0, 0.1, 11), atol=1e-12)
    assert seen[-1] == pytest.approx(0.1)


def test_hold_interpolation_and_one_reference_per_sample_step_at_once() -> None:
    for params, period in ((InnerLoopParameters(interpolation='hold'), 0.1), (InnerLoopParameters(), 0.01)):
        loop = InnerPositionLoop(params)
        q = np.zeros(2)
        loop.command(q, q, 0.0)
        loop.command(q, q, 0.01)
        loop.set_reference(np.array([0.1, 0.0]), frame_period=period)
        assert loop.reference_at(0.01)[0] == pytest.approx(0.1)


def test_limits_clip_reference_and_acceleration() -> None:
    params = InnerLoopParameters(reference_limit_rad=0.1, accel_limit=5.0)
    loop = InnerPositionLoop(params)
    np.testing.assert_allclose(loop.set_reference(np.array([0.5, -0.5])), [0.1, -0.1])
    torque = loop.command(np.zeros(2), np.zeros(2))
    alpha = params.acceleration_matrix @ torque
    np.testing.assert_allclose(np.abs(alpha), 5.0)
    assert loop.saturation_count == 2


def test_non_finite_measurement_gives_no_acceleration_on_that_axis() -> None:
    loop = InnerPositionLoop(InnerLoopParameters(coupling_nominal=0.0))
    loop.set_reference(np.array([0.01, 0.01]))
    torque = loop.command(np.array([math.nan, 0.0]), np.zeros(2))
    assert torque[0] == 0.0 and torque[1] > 0.0


def test_decoupling_cancels_the_nominal_cross_coupling() -> None:
    params = InnerLoopParameters()
    loop = InnerPositionLoop(params)
    loop.set_reference(np.array([0.01, 0.0]))
    torque = loop.command(np.zeros(2), np.zeros(2))
    rig = RigParameters()
    alpha = rig.acceleration_matrix @ torque
    assert alpha[1] == pytest.approx(0.0, abs=1e-12)
    assert alpha[0] == pytest.approx(params.kp * 0.01)


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'kp': 0.0}, 'kp'),
    ({'kd': -1.0}, 'kd'),
    ({'m_nominal': (1.0,)}, 'm_nominal'),
    ({'m_nominal': (1.0, -1.0)}, 'm_nominal'),
    ({'coupling_nominal': 1.0}, 'coupling_nominal'),
    ({'accel_limit': math.inf}, 'accel_limit'),
    ({'interpolation': 'cubic'}, 'interpolation'),
])
def test_parameter_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(InnerLoopError, match=match):
        InnerLoopParameters(**kwargs)


def test_design_numbers() -> None:
    p = InnerLoopParameters()
    assert p.natural_frequency_hz() == pytest.approx(math.sqrt(400.0) / (2 * math.pi))
    assert p.damping(0.5) == pytest.approx(28.5 / 40.0)
