import math

import numpy as np
import pytest

from pantilt_hw.plant import RigParameters
from pantilt_tools.experiment.harness import LoopConfig, simulate
from stewart_disturbance.waveforms import AXES, MotionSample


class Tone:
    """A yaw tone as a BaseMotion stand-in: sample(t) for scalars and arrays."""

    def __init__(self, amplitude=0.02, frequency=0.5, axis='yaw'):
        self.a, self.w, self.i = amplitude, 2 * math.pi * frequency, AXES.index(axis)

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        value = np.zeros((6, *t.shape))
        rate = np.zeros_like(value)
        accel = np.zeros_like(value)
        value[self.i] = self.a * np.sin(self.w * t)
        rate[self.i] = self.a * self.w * np.cos(self.w * t)
        accel[self.i] = -self.a * self.w**2 * np.sin(self.w * t)
        return MotionSample(value=value, rate=rate, accel=accel)


class Recorder:
    """A controller that records its calls and answers with a fixed torque."""

    def __init__(self, torque=(0.0, 0.0)):
        self.torque = np.asarray(torque, dtype=float)
        self.calls = []
        self.estimates = {'u': np.zeros(2)}

    def reset(self):
        self.calls.append(('reset', None))

    def update(self, t, error, joint_angle, found):
        self.calls.append(('update', (t, error.copy(), joint_angle.copy(), found)))
        return self.torque

    def inner_command(self, t, joint_angle, joint_rate):
        self.calls.append(('inner', t))
        return self.torque


FAST = dict(render=False, angle_noise_rad=0.0, off_s=1.0, on_s=1.0)


def test_motors_off_the_camera_follows_the_base():
    rig = RigParameters()
    trace = simulate(LoopConfig(rig=rig, **FAST), Tone(), controller=None)
    expected = np.stack([0.02 * np.sin(np.pi * trace.t), 0.15 * 0.02 * np.sin(np.pi * trace.t)], axis=1)
    np.testing.assert_allclose(trace.camera_angle, expected, atol=1e-15)
    np.testing.assert_allclose(trace.base_angle, expected, atol=1e-15)
    assert not trace.diverged
    assert len(trace.t) == 201


def test_call_order_stamps_and_delay():
    recorder = Recorder()
    trace = simulate(LoopConfig(frame_rate_hz=10.0, delay_frames=1, **FAST), Tone(), recorder)
    kinds = [kind for kind, _ in recorder.calls]
    assert kinds[0] == 'reset' and kinds.count('reset') == 1
    updates = [args for kind, args in recorder.calls if kind == 'update']
    inner = [t for kind, t in recorder.calls if kind == 'inner']
    # control turns on at 1.0 s; the frame exposed at 0.9 s is delivered at 1.0 s
    assert updates[0][0] == pytest.approx(0.9)
    assert len(updates) == 11
    assert inner[0] == pytest.approx(1.0) and len(inner) == 101
    # the error handed over is the camera angle at the capture instant (noise off), signed
    first_t, error, _, found = updates[0]
    assert found
    assert error[0] == pytest.approx(0.02 * math.sin(math.pi * first_t), abs=1e-12)
    assert trace.frame_t[0] == 0.0 and trace.frame_t[-1] == pytest.approx(1.9)


def test_torque_is_applied_and_integrated():
    rig = RigParameters(dac_bits=0, accel_full_scale=math.inf, coupling_actuator=0.0, actuator_lag_s=0.0,
                        friction=0.0)
    torque = np.array([1e-4, 0.0])
    trace = simulate(LoopConfig(rig=rig, **FAST), Tone(amplitude=0.0), Recorder(torque))
    # q = m τ t²/2 from the instant control turned on
    t_on = trace.t - 1.0
    expected = np.where(t_on > 0, 0.5 * rig.m[0] * 1e-4 * t_on**2, 0.0)
    np.testing.assert_allclose(trace.joint_angle[:, 0], expected, rtol=1e-9, atol=1e-15)


def test_occlusion_hides_the_target():
    recorder = Recorder()
    trace = simulate(LoopConfig(occlusions=((1.2, 1.5),), **FAST), Tone(), recorder)
    lost = trace.frame_t[~trace.found]
    np.testing.assert_allclose(lost, [1.2, 1.3, 1.4])
    assert np.all(np.isnan(trace.error[~trace.found]))


def test_divergence_stops_the_run():
    trace = simulate(LoopConfig(**FAST), Tone(amplitude=0.0), Recorder((1.0, 0.0)))
    assert trace.diverged and trace.diverged_at_s < 2.0
    assert trace.t[-1] == trace.diverged_at_s


@pytest.mark.parametrize(
    'kwargs',
    [dict(frame_rate_hz=0.0), dict(delay_frames=-1), dict(off_s=-1.0), dict(image_sign=(1.0, 0.5)),
     dict(occlusions=((2.0, 1.0),)), dict(joint_state_rate_hz=math.nan)],
)
def test_invalid_config_is_refused(kwargs):
    with pytest.raises(ValueError):
        LoopConfig(**kwargs)


def test_a_delivery_precedes_the_joint_state_sample_of_the_same_instant_all_run_long():
    recorder = Recorder()
    simulate(LoopConfig(render=False, off_s=0.0, on_s=80.0), Tone(), recorder)
    calls = recorder.calls[1:]
    late = []
    for i, (kind, args) in enumerate(calls):
        if kind != 'update':
            continue
        delivered = args[0] + 0.1
        following = calls[i + 1]
        preceding = calls[i - 1]
        # the sample of the delivery instant comes right after the update, not before it
        if not (following[0] == 'inner' and following[1] == pytest.approx(delivered, abs=1e-9)):
            late.append(args[0])
        assert not (preceding[0] == 'inner' and preceding[1] == pytest.approx(delivered, abs=1e-9))
    assert late == []
