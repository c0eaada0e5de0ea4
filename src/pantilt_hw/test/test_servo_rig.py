import math

import numpy as np
import pytest

from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.emulator.servo import EmulatedServo
from pantilt_hw.emulator.servo_rig import ServoMounting, ServoRig, ServoRigError
from pantilt_hw.rig import SimulatedRig
from pantilt_hw.rigs import RIGS
from pantilt_hw.scene import CameraParameters


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Outputs:
    def __init__(self) -> None:
        self.frames = []
        self.truths = []

    def frame(self, frame) -> None:
        self.frames.append(frame)

    def ground_truth(self, truth) -> None:
        self.truths.append(truth)


def make(mounting=None, clock=None):
    clock = clock or FakeClock()
    servos = {i: EmulatedServo(i, 'XM430-W350', clock=clock) for i in (1, 2)}
    camera = CameraParameters(width=64, height=48, focal_px=80.0, noise_std=0.0, position_jitter_px=0.0)
    rig = SimulatedRig(RIGS['dynamixel-xm430'], camera, seed=3, sample_rate_hz=200.0,
                       integration_step_s=0.001)
    return ServoRig(rig, servos, mounting), servos, clock


def drive(servo: EmulatedServo, goal_lsb: int) -> None:
    assert servo.write(ct.OPERATING_MODE.address, bytes([0])) == 0
    assert servo.write(ct.GOAL_CURRENT.address, (0).to_bytes(2, 'little', signed=True)) == 0
    assert servo.write(ct.TORQUE_ENABLE.address, bytes([1])) == 0
    assert servo.write(ct.GOAL_CURRENT.address, goal_lsb.to_bytes(2, 'little', signed=True)) == 0


def run_for(servo_rig: ServoRig, seconds: float, clock: FakeClock, outputs: Outputs | None = None) -> None:
    outputs = outputs or Outputs()
    end = servo_rig.rig.time + seconds
    while servo_rig.rig.time < end - 1e-12:
        t_next = servo_rig.step(outputs)
        clock.t = t_next
        servo_rig.advance_to(t_next)


def test_at_rest_the_servos_read_the_zero_position():
    servo_rig, servos, _ = make()
    assert servos[1].value(ct.PRESENT_POSITION) == 2048
    assert servos[2].value(ct.PRESENT_VELOCITY) == 0
    assert np.array_equal(servo_rig.torque, np.zeros(2))


@pytest.mark.parametrize('direction', [1, -1])
def test_goal_current_drives_the_joint_with_kt_and_direction(direction):
    servo_rig, servos, clock = make(ServoMounting(direction=(direction, 1)))
    drive(servos[1], -40)
    run_for(servo_rig, 0.3, clock)
    kt = ct.model_by_name('XM430-W350').torque_constant_nm_per_a
    expected = direction * kt * 0.00269 * -40
    assert servo_rig.torque[0] == pytest.approx(expected, rel=1e-9)
    assert servo_rig.torque[1] == 0.0
    q = servo_rig.rig.plant.joint_angle[0]
    assert math.copysign(1.0, q) == math.copysign(1.0, expected)
    # the encoder reads the joint through the mounting (position = zero + direction · q / LSB), as it
    # was at the start of the last 1 ms step (≤ 2 LSB at this rate) and within its resolution
    position = servos[1].value(ct.PRESENT_POSITION)
    measured_q = direction * (position - 2048) * ct.POSITION_LSB_RAD
    assert measured_q == pytest.approx(q, abs=3 * ct.POSITION_LSB_RAD)
    assert servos[1].value(ct.PRESENT_VELOCITY) < 0          # the servo turns its own way, however mounted
    assert servos[1].value(ct.PRESENT_CURRENT) == pytest.approx(-40, abs=1)


def test_torque_off_and_a_tripped_watchdog_drive_nothing():
    servo_rig, servos, clock = make()
    drive(servos[1], 100)
    assert servos[1].write(ct.BUS_WATCHDOG.address, bytes([5])) == 0     # 100 ms
    servos[1].note_instruction(clock())
    run_for(servo_rig, 0.05, clock)
    assert servo_rig.torque[0] > 0.0
    run_for(servo_rig, 0.1, clock)                                          # no instruction for > 100 ms
    assert servo_rig.torque[0] > 0.0         # the physics does not judge the watchdog: the bus does
    servos[1].tick()
    run_for(servo_rig, 0.001, clock)
    assert servos[1].watchdog_tripped
    assert servo_rig.torque[0] == 0.0
    drive(servos[2], 100)
    run_for(servo_rig, 0.01, clock)
    assert servo_rig.torque[1] > 0.0
    assert servos[2].write(ct.TORQUE_ENABLE.address, bytes([0])) == 0
    run_for(servo_rig, 0.01, clock)
    assert servo_rig.torque[1] == 0.0


def test_frames_and_ground_truth_come_out_at_their_rates():
    servo_rig, _, clock = make()
    outputs = Outputs()
    run_for(servo_rig, 1.0, clock, outputs)
    assert len(outputs.frames) in (9, 10)            # 10 Hz, delivered one frame later
    assert len(outputs.truths) in (200, 201)
    assert len(outputs.frames[0].data) == 64 * 48


def test_a_missing_servo_and_bad_mountings_are_refused():
    clock = FakeClock()
    rig = SimulatedRig(RIGS['dynamixel-xm430'], CameraParameters(width=64, height=48, focal_px=80.0))
    with pytest.raises(ServoRigError, match='ids: no emulated servo with ID 2'):
        ServoRig(rig, {1: EmulatedServo(1, clock=clock)})
    for kwargs, match in (({'ids': (1, 1)}, 'ids'), ({'direction': (1, 0)}, 'direction'),
                          ({'torque_constant_nm_per_a': (1.0, -1.0)}, 'torque_constant')):
        with pytest.raises(ServoRigError, match=match):
            ServoMounting(**kwargs)


def test_a_physics_thread_held_up_catches_up_with_the_wall_clock_instead_of_running_late():
    import threading

    servo_rig, _, _ = make()
    wall = {'t': 100.0}
    stop = threading.Event()

    class Catch(Outputs):
        def ground_truth(self, truth) -> None:
            super().ground_truth(truth)
            if truth.stamp_s >= 0.5:
                stop.set()

    def clock() -> float:
        return wall['t']

    def jump() -> None:      # the wall clock jumps 0.5 s as the rig starts: it is 0.5 s behind at once
        wall['t'] = 100.5

    outputs = Catch()
    runner = threading.Thread(target=servo_rig.run, args=(outputs, stop),
                              kwargs={'clock': clock, 'on_start': jump})
    runner.start()
    runner.join(timeout=10.0)
    assert not runner.is_alive()
    assert servo_rig.pacer.overruns == 0                       # no re-anchor
    assert servo_rig.rig.time >= 0.5                            # caught up with the wall clock
    assert [round(t.stamp_s, 3) for t in outputs.truths[:3]] == [0.0, 0.005, 0.01]   # nothing skipped


def test_a_goal_current_acts_from_its_arrival_not_from_the_next_physics_step():
    clock = FakeClock()
    servo = EmulatedServo(1, 'XM430-W350', clock=clock)
    drive(servo, 0)
    assert servo.take_mean_drive_lsb() == 0.0                   # the first take: the current now
    clock.t = 0.0005
    servo.write(ct.GOAL_CURRENT.address, (100).to_bytes(2, 'little', signed=True))
    clock.t = 0.002
    assert servo.take_mean_drive_lsb() == pytest.approx(75.0)    # 100 for 1.5 ms of the 2 ms step
    clock.t = 0.003
    servo.write(ct.GOAL_CURRENT.address, (-20).to_bytes(2, 'little', signed=True))
    clock.t = 0.009                                              # the physics thread stalled: it catches up
    assert servo.take_mean_drive_lsb(until=0.004) == pytest.approx((100 + -20) / 2)
    assert servo.take_mean_drive_lsb(until=0.006) == pytest.approx(-20.0)
    servo.tick()                                                 # no watchdog set: nothing trips
    servo.write(ct.TORQUE_ENABLE.address, bytes([0]))            # torque off at 9 ms
    assert servo.take_mean_drive_lsb(until=0.008) == pytest.approx(-20.0)
    clock.t = 0.010
    assert servo.take_mean_drive_lsb() == pytest.approx(-20.0 / 2)   # off from 9 ms on
    clock.t = 0.012
    assert servo.take_mean_drive_lsb() == 0.0


def test_a_step_is_integrated_stretch_by_stretch_where_the_current_changed():
    # One 2 ms step with 100 codes for its first 0.5 ms only, against the same impulse spread evenly over
    # it; then 50 ms without current. The joint rate ends the same, the angle does not: the early push had
    # 0.75 ms longer to act (the mean held for the whole step, as before, gives the two the same angle).
    ends = []
    for early in (True, False):
        servo_rig, servos, clock = make()
        drive(servos[1], 0)
        servo_rig.step(Outputs())
        for servo in servos.values():
            servo.take_drive_segments()                          # the first take: from now on
        start = servo_rig.rig.time
        if early:
            servos[1].write(ct.GOAL_CURRENT.address, (100).to_bytes(2, 'little', signed=True))
            clock.t = 0.0005
            servos[1].write(ct.GOAL_CURRENT.address, (0).to_bytes(2, 'little', signed=True))
        else:
            servos[1].write(ct.GOAL_CURRENT.address, (25).to_bytes(2, 'little', signed=True))
        clock.t = 0.002
        servo_rig.advance_to(start + 0.002)
        servos[1].write(ct.GOAL_CURRENT.address, (0).to_bytes(2, 'little', signed=True))
        for k in range(2, 27):
            clock.t = 0.002 * k
            servo_rig.advance_to(start + 0.002 * k)
        ends.append((servo_rig.rig.plant.joint_angle[0], servo_rig.rig.plant.joint_rate[0]))
    (q_early, v_early), (q_even, v_even) = ends
    assert v_early == pytest.approx(v_even, rel=0.01)
    assert q_early - q_even == pytest.approx(v_even * 0.75e-3 / math.exp(-4.77 * 0.05), rel=0.3)
