import math

import numpy as np
import pytest

from pantilt_hw.camera_timing import CameraTiming, CameraTimingError
from pantilt_hw.drivers import DriverError, DriverState
from pantilt_hw.drivers.sim import (
    GROUND_TRUTH_NAMES,
    BaseCoverage,
    BaseMotionBuffer,
    SimDriver,
    yaw_pitch_from_quaternion,
)
from pantilt_hw.plant import RigParameters
from pantilt_hw.scene import CameraParameters


def quaternion(yaw, pitch, roll=0.0):
    """q of Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@pytest.mark.parametrize('yaw, pitch, roll', [
    (0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0), (-0.2, 0.05, 0.0), (0.03, -0.02, 0.3),
    (2.0, 1.2, -1.0)])
def test_yaw_pitch_from_quaternion(yaw, pitch, roll):
    got = yaw_pitch_from_quaternion(*quaternion(yaw, pitch, roll))
    assert got == pytest.approx((yaw, pitch), abs=1e-12)


def test_yaw_pitch_from_quaternion_refuses_zero_and_nan():
    with pytest.raises(ValueError, match='quaternion'):
        yaw_pitch_from_quaternion(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='quaternion'):
        yaw_pitch_from_quaternion(math.nan, 0.0, 0.0, 1.0)


def tone(t, a=0.02, f=0.5):
    w = 2 * math.pi * f
    return a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)


def test_base_buffer_interpolates_a_tone_between_sparse_samples():
    buf = BaseMotionBuffer()
    for i in range(21):                       # 10 Hz samples of a 0.5 Hz tone on yaw, -pitch
        t = i * 0.1
        v, r, a = tone(t)
        buf.add(t, (v, -v), (r, -r), (a, -a))
    for t in np.linspace(0.0, 2.0, 57):
        s = buf.sample(t)
        v, r, a = tone(t)
        assert s.coverage is BaseCoverage.INTERPOLATED
        np.testing.assert_allclose(s.value, (v, -v), atol=2e-8)         # quintic: O(h⁶)
        np.testing.assert_allclose(s.rate, (r, -r), atol=1e-6)
        np.testing.assert_allclose(s.accel, (a, -a), atol=5e-5)


def test_base_buffer_edges():
    buf = BaseMotionBuffer(hold_after_s=0.05)
    assert buf.sample(1.0).coverage is BaseCoverage.NONE
    np.testing.assert_array_equal(buf.sample(1.0).value, (0.0, 0.0))
    buf.add(1.0, (0.1, 0.2), (1.0, 0.0), (0.0, 2.0))
    assert buf.sample(0.5).coverage is BaseCoverage.BEFORE
    np.testing.assert_array_equal(buf.sample(0.5).value, (0.0, 0.0))
    np.testing.assert_allclose(buf.sample(1.0).value, (0.1, 0.2))
    s = buf.sample(1.04)                      # Taylor extrapolation
    assert s.coverage is BaseCoverage.EXTRAPOLATED
    np.testing.assert_allclose(s.value, (0.1 + 0.04, 0.2 + 0.5 * 2.0 * 0.04**2))
    s = buf.sample(3.0)                       # held after hold_after_s
    np.testing.assert_allclose(s.value, (0.1 + 0.05, 0.2 + 0.5 * 2.0 * 0.05**2))
    np.testing.assert_array_equal(s.rate, (0.0, 0.0))
    buf.add(1.0, (0.3, 0.0), (0.0, 0.0), (0.0, 0.0))          # same stamp: replaced
    np.testing.assert_allclose(buf.sample(1.0).value, (0.3, 0.0))
    with pytest.raises(ValueError, match='finite'):
        buf.add(2.0, (math.nan, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert buf.last_time == pytest.approx(1.0)


def test_base_buffer_prunes_old_samples():
    buf = BaseMotionBuffer(keep_s=1.0)
    for i in range(1000):
        buf.add(i * 0.01, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    buf.sample(9.0)
    assert len(buf._times) < 250


def test_driver_state_machine():
    driver = SimDriver(camera=CameraParameters(noise_std=0.0, position_jitter_px=0.0))
    with pytest.raises(DriverError, match='closed'):
        driver.read_state()
    with pytest.raises(DriverError, match='closed'):
        driver.enable()
    driver.open()
    assert driver.state is DriverState.OPEN
    with pytest.raises(DriverError, match='not enabled'):
        driver.write_torque((1e-3, 0.0))
    driver.enable()
    driver.write_torque((1e-3, 0.0))
    assert driver.plant.torque_command[0] != 0.0
    driver.set_fault('amplifier over-temperature')
    assert driver.state is DriverState.FAULT and driver.fault == 'amplifier over-temperature'
    np.testing.assert_array_equal(driver.plant.torque_command, (0.0, 0.0))
    with pytest.raises(DriverError, match='over-temperature'):
        driver.enable()
    driver.clear_fault()
    driver.enable()
    driver.write_torque((1e-3, 0.0))
    driver.disable()
    np.testing.assert_array_equal(driver.plant.torque_command, (0.0, 0.0))
    driver.close()
    assert driver.state is DriverState.CLOSED


def test_motors_off_the_camera_follows_the_base():
    with SimDriver(camera=CameraParameters(noise_std=0.0, position_jitter_px=0.0)) as driver:
        for i in range(301):
            t = i * 0.01
            v, r, a = tone(t)
            driver.base_motion.add(t, (v, 0.5 * v), (r, 0.5 * r), (a, 0.5 * a))
        for _ in range(250):
            driver.advance(0.01)
            truth = driver.ground_truth()
            v, r, _ = tone(driver.time)
            theta = (v + 0.15 * 0.5 * v, 0.5 * v + 0.15 * v)     # c_d = 0.15
            np.testing.assert_allclose(truth.base, theta, atol=1e-9)
            np.testing.assert_array_equal(truth.camera, truth.base)
            np.testing.assert_array_equal(truth.joint, (0.0, 0.0))
            np.testing.assert_allclose(truth.camera_rate, (r * 1.075, r * 0.65), atol=1e-7)
        assert len(truth.positions()) == len(truth.velocities()) == len(GROUND_TRUTH_NAMES)


def test_capture_sees_the_camera_angle():
    with SimDriver(camera=CameraParameters(noise_std=0.0, position_jitter_px=0.0)) as driver:
        driver.base_motion.add(0.0, (0.01, 0.0), (0.0, 0.0), (0.0, 0.0))
        image = driver.capture()
        cols = np.nonzero(image < 128)[1]
        u = 319.5 + 800 * math.tan(0.01)        # camera yawed left: target right of centre
        assert cols.mean() == pytest.approx(u, abs=0.1)
        assert driver.capture(target_visible=False).min() == 235


def test_step_torque_response_through_the_driver():
    rig = RigParameters(dac_bits=0, actuator_lag_s=0.0, coupling_actuator=0.0)
    with SimDriver(rig=rig, camera=CameraParameters(noise_std=0.0, position_jitter_px=0.0)) as driver:
        driver.enable()
        driver.write_torque((1e-3, 0.0))
        for _ in range(100):
            driver.advance(0.01)
        sample = driver.read_state()
        b, alpha, t = 0.5, 2132.0 * 1e-3, 1.0
        q = alpha / b * (t - (1 - math.exp(-b * t)) / b)          # q'' = α − b q'
        assert sample.stamp_s == pytest.approx(1.0)
        assert sample.position[0] == pytest.approx(q, rel=1e-9)
        assert sample.velocity[0] == pytest.approx(alpha / b * (1 - math.exp(-b * t)), rel=1e-9)
        np.testing.assert_allclose(sample.effort, (1e-3, 0.0))


def test_same_seed_same_simulation():
    def run(seed):
        rig = RigParameters(rvdt_noise_rad=1e-4)
        with SimDriver(rig=rig, seed=seed) as driver:
            driver.enable()
            driver.write_torque((1e-4, 1e-6))
            frames, angles = [], []
            for _ in range(3):
                driver.advance(0.1)
                frames.append(driver.capture().copy())
                angles.append(driver.read_state().position)
            return frames, angles
    (f1, a1), (f2, a2), (f3, a3) = run(1), run(1), run(2)
    assert all(np.array_equal(x, y) for x, y in zip(f1, f2)) and np.array_equal(a1, a2)
    assert not np.array_equal(f1[0], f3[0]) and not np.array_equal(a1, a3)


# -- camera timing -------------------------------------------------------------------------------------
def test_camera_timing_defaults_are_the_papers():
    timing = CameraTiming()
    assert timing.frame_period_s == pytest.approx(0.1)
    assert timing.exposure_time(7) == pytest.approx(0.7)
    assert timing.delivery_delay(np.random.default_rng(0)) == pytest.approx(0.1)


def test_camera_timing_delay_and_jitter():
    timing = CameraTiming(frame_rate_hz=20.0, delay_frames=2, extra_delay_s=0.01, jitter_s=0.02)
    rng = np.random.default_rng(0)
    delays = np.array([timing.delivery_delay(rng) for _ in range(500)])
    assert delays.min() >= 0.11 and delays.max() <= 0.13
    assert delays.std() == pytest.approx(0.02 / math.sqrt(12), rel=0.15)


@pytest.mark.parametrize('t, visible', [(0.0, True), (1.0, False), (1.5, False), (2.0, True), (5.0, False),
                                        (5.99, False), (6.0, True)])
def test_occlusion_windows(t, visible):
    assert CameraTiming(occlusions=((1.0, 2.0), (5.0, 6.0))).target_visible(t) is visible


def test_target_motion():
    timing = CameraTiming(target_offset=(0.01, 0.0), target_motion_amplitude=(0.0, 0.02),
                          target_motion_frequency_hz=0.25)
    assert timing.target_offset_at(0.0) == pytest.approx((0.01, 0.0))
    assert timing.target_offset_at(1.0) == pytest.approx((0.01, 0.02))


@pytest.mark.parametrize('kwargs, field', [
    (dict(frame_rate_hz=0.0), 'frame_rate_hz'), (dict(delay_frames=-1), 'delay_frames'),
    (dict(delay_frames=1.5), 'delay_frames'), (dict(extra_delay_s=-0.1), 'extra_delay_s'),
    (dict(jitter_s=math.nan), 'jitter_s'), (dict(occlusions=((2.0, 1.0),)), 'occlusions'),
    (dict(occlusions=((1.0,),)), 'occlusions'), (dict(target_offset=(0.0,)), 'target_offset'),
    (dict(target_motion_amplitude=(2.0, 0.0)), 'target_motion_amplitude'),
    (dict(target_motion_frequency_hz=-1.0), 'target_motion_frequency_hz')])
def test_camera_timing_refuses_invalid_values(kwargs, field):
    with pytest.raises(CameraTimingError, match=field):
        CameraTiming(**kwargs)
