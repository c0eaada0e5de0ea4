import math

import numpy as np
import pytest

from pantilt_hw.plant import PanTiltPlant, PlantError, RigParameters

IDEAL = dict(dac_bits=0, accel_full_scale=math.inf, coupling_actuator=0.0, coupling_base=0.0)


def step_response(a: float, b: float, lag: float, t: float) -> tuple[float, float]:
    """q(t), q'(t) of q'' + b q' = a (1 - exp(-t/lag)) from rest (lag 0: a constant)."""
    if lag == 0.0:
        rate = a / b * (1.0 - math.exp(-b * t))
        angle = a / b * (t - (1.0 - math.exp(-b * t)) / b)
        return angle, rate
    c = 1.0 / (b - 1.0 / lag)
    k = -a / b + a * c
    rate = a / b - a * c * math.exp(-t / lag) + k * math.exp(-b * t)
    angle = a * t / b + a * c * lag * (math.exp(-t / lag) - 1.0) - k / b * (math.exp(-b * t) - 1.0)
    return angle, rate


@pytest.mark.parametrize('lag', [0.0, 0.01, 0.05])
@pytest.mark.parametrize('dt', [0.001, 0.013, 0.1])
def test_step_torque_matches_analytic_solution(lag, dt):
    params = RigParameters(actuator_lag_s=lag, friction=0.5, **IDEAL)
    plant = PanTiltPlant(params)
    torque = np.array([1e-3, -2e-5])
    plant.set_torque_command(torque)
    steps = round(2.0 / dt)
    for _ in range(steps):
        plant.advance(dt)
    t = steps * dt
    for k in range(2):
        angle, rate = step_response(params.m[k] * torque[k], params.friction, lag, t)
        assert plant.joint_angle[k] == pytest.approx(angle, rel=1e-9, abs=1e-12)
        assert plant.joint_rate[k] == pytest.approx(rate, rel=1e-9, abs=1e-12)
    assert plant.time == pytest.approx(t)


def test_one_long_step_equals_many_short_steps():
    plant_a, plant_b = PanTiltPlant(), PanTiltPlant()
    for plant in (plant_a, plant_b):
        plant.set_torque_command([2e-3, 1e-4])
    plant_a.advance(0.5)
    for _ in range(500):
        plant_b.advance(0.001)
    np.testing.assert_allclose(plant_a.joint_angle, plant_b.joint_angle, rtol=1e-9)
    np.testing.assert_allclose(plant_a.applied_torque, plant_b.applied_torque, rtol=1e-9)


def test_motors_off_camera_follows_base():
    params = RigParameters()
    plant = PanTiltPlant(params)
    for _ in range(100):
        plant.advance(0.01)
    theta = PanTiltPlant.effective_base_angle(0.03, -0.02, params)
    np.testing.assert_allclose(theta, [0.03 - 0.15 * 0.02, -0.02 + 0.15 * 0.03])
    np.testing.assert_array_equal(plant.camera_angle(theta), theta)


def test_actuator_coupling_moves_the_other_axis():
    params = RigParameters(dac_bits=0, accel_full_scale=math.inf)
    plant = PanTiltPlant(params)
    plant.set_torque_command([0.0, 1e-4])
    plant.advance(1.0)
    pan_alone = step_response(0.10 * params.m[1] * 1e-4, params.friction, params.actuator_lag_s, 1.0)[0]
    assert plant.joint_angle[0] == pytest.approx(pan_alone, rel=1e-9)


@pytest.mark.parametrize(
    ('request_accel', 'expected_accel', 'saturated'),
    [
        (0.0, 0.0, False),
        (1.0, round(1.0 / (40.0 / 4096)) * 40.0 / 4096, False),
        (-19.99, round(-19.99 / (40.0 / 4096)) * 40.0 / 4096, False),
        (25.0, 20.0 - 40.0 / 4096, True),
        (-25.0, -20.0, True),
    ],
)
def test_dac_quantisation_and_saturation(request_accel, expected_accel, saturated):
    params = RigParameters()
    plant = PanTiltPlant(params)
    request = np.array([request_accel / params.m[0], request_accel / params.m[1]])
    out, sat = plant.quantise_torque(request)
    np.testing.assert_allclose(out * np.array(params.m), [expected_accel] * 2, rtol=1e-12, atol=1e-12)
    assert list(sat) == [saturated, saturated]


def test_rvdt_resolution_and_noise():
    params = RigParameters(rvdt_resolution_rad=1e-3, **IDEAL)
    plant = PanTiltPlant(params)
    plant.set_torque_command([1e-4, 0.0])
    plant.advance(0.3)
    angle, _ = plant.measure_joints()
    assert angle[0] == pytest.approx(round(plant.joint_angle[0] / 1e-3) * 1e-3)
    noisy = PanTiltPlant(RigParameters(rvdt_noise_rad=1e-4), seed=3)
    samples = np.array([noisy.measure_joints()[0] for _ in range(4000)])
    assert samples.std(axis=0) == pytest.approx([1e-4, 1e-4], rel=0.1)


@pytest.mark.parametrize(
    'kwargs',
    [
        dict(m=(0.0, 1.0)),
        dict(m=(1.0,)),
        dict(m=(1.0, math.nan)),
        dict(friction=-0.1),
        dict(actuator_lag_s=-1.0),
        dict(dac_bits=-1),
        dict(accel_full_scale=0.0),
        dict(coupling_base=1.5),
        dict(coupling_actuator=-1.0),
        dict(rvdt_noise_rad=-1e-3),
    ],
)
def test_invalid_parameters_are_refused(kwargs):
    with pytest.raises(PlantError):
        RigParameters(**kwargs)


@pytest.mark.parametrize('command', [[1.0], [math.nan, 0.0], [0.0, math.inf], [[0.0, 0.0]]])
def test_malformed_commands_are_refused(command):
    with pytest.raises(PlantError):
        PanTiltPlant().set_torque_command(command)


@pytest.mark.parametrize('dt', [0.0, -0.01, math.nan, math.inf])
def test_invalid_step_is_refused(dt):
    with pytest.raises(PlantError):
        PanTiltPlant().advance(dt)


@pytest.mark.parametrize('params', [RigParameters(), RigParameters(dac_bits=0), RigParameters(dac_bits=3)])
def test_scalar_command_path_equals_the_array_dac_model(params):
    plant = PanTiltPlant(params)
    rng = np.random.default_rng(7)
    for scale in (1e-5, 1e-3, 3e-2):
        for _ in range(200):
            request = rng.normal(0.0, scale, 2)
            plant.set_torque_command(request)
            out, saturated = plant.quantise_torque(request)
            np.testing.assert_array_equal(plant.torque_command, out)
            np.testing.assert_array_equal(plant.dac_saturated, saturated)
