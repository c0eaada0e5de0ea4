import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Transform, Twist
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from pantilt_hw.device_loop import DeviceLoop
from pantilt_hw.drivers import DriverState
from pantilt_hw.hardware_config import build_config
from pantilt_hw.hardware_node import HardwareNode, start

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_driver import FakeDriver, fake_backend
from node_support import GUARD_S, RELIABLE, signal_when_active, spin_until


class Probe(Node):
    """Records the hardware node's outputs; publishes commands, acks and base motion."""

    def __init__(self, name='probe'):
        super().__init__(name)
        self.truth, self.joint_states, self.images, self.clock = [], [], [], None
        self.create_subscription(Clock, '/clock', self._on_clock, RELIABLE)
        self.create_subscription(JointState, '/sim/ground_truth', self.truth.append, RELIABLE)
        self.create_subscription(JointState, '/pantilt/joint_states', self.joint_states.append, RELIABLE)
        self.create_subscription(Image, '/camera/image_raw', self._on_image, qos_profile_sensor_data)
        self.command = self.create_publisher(Float64MultiArray, '/pantilt/effort_command', RELIABLE)
        self.ack = self.create_publisher(Header, '/control/processed', RELIABLE)
        self.base = self.create_publisher(MultiDOFJointTrajectory, '/stewart/base_motion', RELIABLE)
        self.on_image = None

    def _on_clock(self, msg):
        self.clock = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_image(self, msg):
        self.images.append(msg)
        if self.on_image is not None:
            self.on_image(msg)

    def send(self, data):
        self.command.publish(Float64MultiArray(data=[float(x) for x in data]))


def hardware(**params):
    return HardwareNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def base_motion_message(duration_s=4.0, step_s=0.01, amplitude=0.01, frequency=0.5):
    """One message: a yaw tone sampled every step_s from t = 0 (value, rate, accel)."""
    msg = MultiDOFJointTrajectory(joint_names=['base'])
    w = 2 * math.pi * frequency
    for i in range(int(duration_s / step_s) + 1):
        t = i * step_s
        yaw = amplitude * math.sin(w * t)
        point = MultiDOFJointTrajectoryPoint()
        transform = Transform()
        transform.rotation.z, transform.rotation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        rate, accel = Twist(), Twist()
        rate.angular.z = amplitude * w * math.cos(w * t)
        accel.angular.z = -amplitude * w * w * math.sin(w * t)
        point.transforms, point.velocities, point.accelerations = [transform], [rate], [accel]
        point.time_from_start.sec, point.time_from_start.nanosec = int(t), round((t % 1) * 1e9)
        msg.points.append(point)
    return msg


# -- configuration ------------------------------------------------------------------------------------
def test_defaults_build_the_reference_rig(ros):
    node = ros[1](hardware())
    config = build_config(node.parameter_values(), node.backend)
    sim = config.driver
    assert sim.rig.m == (2132.0, 79100.0) and sim.rig.dac_bits == 12
    np.testing.assert_allclose(config.limits.torque_limit, (20 / 2132.0, 20 / 79100.0))
    assert sim.camera.focal_px == 800.0 and sim.timing.frame_rate_hz == 10.0
    assert sim.timing.delay_frames == 1 and config.joint_state_rate_hz == 100.0


@pytest.mark.parametrize('name, value, match', [
    ('safety.position_min', [1.0, -0.6], 'position_min'),
    ('safety.torque_limit', [0.01], 'torque_limit'),
    ('rig.m', [1.0, -2.0], 'rig.m'),
    ('camera.occlusions', [1.0, 2.0, 3.0], 'occlusions'),
    ('camera.occlusions', [2.0, 1.0], 'occlusions'),
    ('camera.target_level', 250, 'target_level'),
    ('lockstep', True, 'sim_time'),
    ('integration_step_s', 0.009, None),          # valid: ≤ the 10 ms joint-state period
])
def test_parameter_sets_are_checked_across_parameters(ros, name, value, match):
    node = ros[1](hardware())
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert result.successful == (match is None)
    if match is not None:
        assert match in result.reason


def test_config_file_mirrors_the_defaults(ros):
    path = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'config' / 'hardware.yaml'
    if not path.is_file():
        pytest.skip('not in the pantilt workspace')

    def flatten(tree, prefix=''):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from flatten(value, f'{prefix}{key}.')
            else:
                yield f'{prefix}{key}', value

    values = dict(flatten(yaml.safe_load(path.read_text())['hardware']['ros__parameters']))
    node = ros[1](hardware())
    # the process's scheduling (pantilt_runtime.realtime), declared beside the simulator's parameters
    assert values.pop('thread_priority') == node.get_parameter('thread_priority').value == 0
    defaults = node.parameter_values()
    assert set(values) <= set(defaults)
    assert {k for k, v in defaults.items() if v is not None} == set(values)
    for key, value in values.items():
        assert value == defaults[key], key


def test_read_only_and_range_checked_parameters(ros):
    node = ros[1](hardware())
    assert not node.set_parameters([Parameter('backend', value='sim')])[0].successful
    assert not node.set_parameters([Parameter('joint_state_rate_hz', value=50.0)])[0].successful
    assert not node.set_parameters([Parameter('rig.dac_bits', value=40)])[0].successful


def test_unknown_backend_fails_configure(ros):
    node = ros[1](hardware(backend='stepper'))
    assert 'unknown backend' in start(node)
    assert node.config is None and not node.active


@pytest.mark.parametrize('args', [['-p', 'backend:=foo'], ['-p', 'rig.friction:=-1.0'],
                                  ['-p', 'lockstep:=true']])
def test_invalid_parameters_at_start_exit_non_zero_without_traceback(args):
    proc = subprocess.run([sys.executable, '-m', 'pantilt_hw.hardware_node', '--ros-args', *args],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 1
    assert 'Traceback' not in proc.stderr


# -- lifecycle ----------------------------------------------------------------------------------------
def test_lifecycle_through_services_and_commands_only_when_active(ros):
    executor, add = ros
    node = add(hardware(sim_time=True, real_time_factor=1.0, **{'safety.command_timeout_s': 60.0}))
    probe = add(Probe())
    change = probe.create_client(ChangeState, '/hardware/change_state')
    get = probe.create_client(GetState, '/hardware/get_state')

    def transition(tid):
        future = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        executor.spin_until_future_complete(future, timeout_sec=GUARD_S)
        return future.result().success

    def state():
        future = get.call_async(GetState.Request())
        executor.spin_until_future_complete(future, timeout_sec=GUARD_S)
        return future.result().current_state.id

    assert change.wait_for_service(timeout_sec=GUARD_S)
    assert state() == State.PRIMARY_STATE_UNCONFIGURED
    assert transition(Transition.TRANSITION_CONFIGURE)
    assert state() == State.PRIMARY_STATE_INACTIVE
    spin_until(executor, lambda: len(probe.joint_states) > 5)          # state while inactive
    probe.send([0.005, 0.0001])
    spin_until(executor, lambda: node.safety.counters.dropped.get('inactive', 0) == 1)
    np.testing.assert_array_equal(node.driver.plant.torque_command, (0.0, 0.0))
    assert transition(Transition.TRANSITION_ACTIVATE)
    probe.send([0.005, 0.0001])
    spin_until(executor, lambda: node.driver.plant.torque_command[0] != 0.0)
    expected, _ = node.driver.plant.quantise_torque([0.005, 0.0001])
    np.testing.assert_array_equal(node.driver.plant.torque_command, expected)
    n = len(probe.joint_states)
    spin_until(executor, lambda: len(probe.joint_states) > n + 10 and probe.joint_states[-1].effort[0] > 4e-3)
    assert transition(Transition.TRANSITION_DEACTIVATE)
    np.testing.assert_array_equal(node.driver.plant.torque_command, (0.0, 0.0))
    n = len(probe.joint_states)
    spin_until(executor, lambda: len(probe.joint_states) > n + 50)        # still publishing
    assert abs(probe.joint_states[-1].effort[0]) < 1e-6                    # the lag decayed to zero
    assert transition(Transition.TRANSITION_CLEANUP)
    assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.driver is None


def test_watchdog_trip_and_recovery_on_sim_time(ros):
    # Lock-step holds the simulation while the probe handles an image (image k arrives at t = 0.1·(k+1)),
    # so the node's state is inspected at known sim instants.
    executor, add = ros
    node = add(hardware(sim_time=True, lockstep=True, lockstep_timeout_s=60.0, lockstep_base_motion=False))
    probe = add(Probe())
    seen = []

    def script(msg):
        k = len(probe.images) - 1
        seen.append((k, node.loop.now(), node.safety.watchdog.tripped, node.driver.plant.torque_command[0]))
        if k in (0, 4):
            probe.send([2e-4 - 1e-4 * k / 4, 0.0])      # small: far from the travel limits
        probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))

    probe.on_image = script
    assert start(node) == ''
    spin_until(executor, lambda: len(seen) >= 7)
    t = [round(s[1], 9) for s in seen]
    assert t[:7] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    tripped = [s[2] for s in seen[:7]]
    torque = [s[3] != 0.0 for s in seen[:7]]
    # command at 0.1: fresh through 0.4 (age 0.3 s), stale at 0.5; the command at 0.5 recovers.
    assert tripped == [False, False, False, False, True, False, False]
    assert torque == [False, True, True, True, False, True, True]
    assert node.safety.watchdog.trips == 1


def test_malformed_commands_are_dropped_and_counted(ros):
    executor, add = ros
    node = add(hardware(sim_time=True, real_time_factor=5.0))
    probe = add(Probe())
    assert start(node) == ''
    probe.send([0.001])
    probe.send([math.nan, 0.0])
    probe.send([0.0, math.inf, 1.0])
    probe.send([0.0, math.inf])
    probe.command.publish(b'\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x02\x00')   # cut short
    probe.command.publish(b'\x01\x00\x00\x00')                                     # no CDR header
    spin_until(executor,
               lambda: node.safety.counters.dropped_total == 4 and node.undecodable['commands'] == 2)
    assert node.safety.counters.dropped == {'wrong_length': 2, 'non_finite': 2}
    assert node.safety.counters.accepted == 0
    np.testing.assert_array_equal(node.driver.plant.torque_command, (0.0, 0.0))


def test_motors_off_the_camera_follows_the_base_and_images_are_delayed(ros):
    executor, add = ros
    node = add(hardware(sim_time=True, lockstep=True, lockstep_timeout_s=60.0))
    probe = add(Probe())
    delivered = []

    def ack(msg):          # the simulation waits for this ack: its time is the delivery instant
        delivered.append(node.loop.now())
        probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))

    probe.on_image = ack
    assert start(node) == ''         # the simulation waits at t = 0 for the base motion
    probe.base.publish(base_motion_message())
    spin_until(executor, lambda: len(probe.images) >= 10)
    for image, t in zip(probe.images, delivered):
        assert image.encoding == 'mono8' and (image.width, image.height) == (640, 480)
        assert t == pytest.approx(stamp_s(image) + 0.1, abs=1e-9)          # delivered one frame later
    assert [round(stamp_s(i), 9) for i in probe.images[:3]] == [0.0, 0.1, 0.2]
    for truth in probe.truth[:150]:
        t = stamp_s(truth)
        yaw = 0.01 * math.sin(math.pi * t)
        pan_camera, pan_joint, pan_base, tilt_camera, tilt_joint, tilt_base = truth.position
        assert pan_base == pytest.approx(yaw, abs=1e-9)                    # quintic interpolation
        assert tilt_base == pytest.approx(0.15 * yaw, abs=1e-9)            # c_d
        assert pan_camera == pan_base + pan_joint and pan_joint == 0.0
        assert tilt_camera == tilt_base + tilt_joint
        assert truth.velocity[2] == pytest.approx(0.01 * math.pi * math.cos(math.pi * t), abs=1e-7)
    assert node.loop.counters.lockstep_misses == {'image': 0, 'joint_states': 0}
    assert node.loop.base_wait.misses == 0


def run_lockstep(executor, add, name, frames=25):
    node = add(hardware(sim_time=True, lockstep=True, lockstep_joint_states=True, lockstep_timeout_s=60.0,
                        seed=5))
    probe = add(Probe(name))

    def control(msg):      # P control on the disc's column/row: centroid of the dark pixels
        image = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width)
        rows, cols = np.nonzero(image < 128)
        yaw, pitch = (cols.mean() - 319.5) / 800.0, (rows.mean() - 239.5) / 800.0
        probe.send([-2.0 * yaw / 2132.0, 2.0 * pitch / 79100.0])
        probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))

    def joint_ack(msg):    # an inner loop acking each joint-state sample
        probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='joint_states'))

    probe.on_image = control
    probe.create_subscription(JointState, '/pantilt/joint_states', joint_ack, RELIABLE)
    assert start(node) == ''
    probe.base.publish(base_motion_message())
    spin_until(executor, lambda: len(probe.images) >= frames)
    node.trigger_deactivate()
    truth = [(round(stamp_s(m) * 1e9), tuple(m.position), tuple(m.velocity)) for m in probe.truth]
    misses = dict(node.loop.counters.lockstep_misses)
    executor.remove_node(probe)
    probe.destroy_node()
    node.trigger_cleanup()
    return truth, misses


def test_two_lockstep_runs_give_the_same_trajectory(ros):
    executor, add = ros
    first, misses_1 = run_lockstep(executor, add, 'controller_a')
    second, misses_2 = run_lockstep(executor, add, 'controller_b')
    n = min(len(first), len(second))
    assert n >= 240                                           # 2.4 s of sim time at 100 Hz
    assert first[:n] == second[:n]
    assert misses_1 == misses_2 == {'image': 0, 'joint_states': 0}
    joint = np.array([p[1] for _, p, _ in first[:n]])
    assert np.abs(joint).max() > 1e-4                        # the controller did move the joints


def test_lockstep_on_images_only_keeps_no_joint_state_acks(ros):
    executor, add = ros
    node = add(hardware(sim_time=True, lockstep=True, lockstep_joint_states=False, lockstep_timeout_s=60.0,
                        lockstep_base_motion=False))
    probe = add(Probe())
    kept = []

    def on_image(msg):
        kept.append(len(node.loop.acks))
        probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))

    probe.on_image = on_image
    probe.create_subscription(
        JointState, '/pantilt/joint_states',
        lambda m: probe.ack.publish(Header(stamp=m.header.stamp, frame_id='joint_states')), RELIABLE)
    assert start(node) == ''
    spin_until(executor, lambda: len(probe.images) >= 30 and node.loop.counters.acks_stale >= 200)
    node.trigger_deactivate()
    assert node.loop.counters.lockstep_misses['image'] == 0
    assert max(kept) <= 1                              # at most an image ack not yet consumed
    assert len(node.loop.acks) <= 1


# -- shutdown -----------------------------------------------------------------------------------------
@pytest.mark.parametrize(('sig', 'args'), [
    (signal.SIGINT, ['-p', 'sim_time:=true']),
    (signal.SIGTERM, ['-p', 'sim_time:=true']),
    (signal.SIGINT, ['-p', 'sim_time:=true', '-p', 'lockstep:=true', '-p', 'lockstep_timeout_s:=0.001',
                     '-p', 'lockstep_base_motion:=false']),
])
def test_a_signal_is_a_clean_stop(sig, args):
    # The simulation runs flat out (publishing all the time) when the signal lands.
    command = [sys.executable, '-m', 'pantilt_hw.hardware_node', '--ros-args', *args]
    code, text = signal_when_active(command, sig)
    assert code == 0, text
    assert 'Traceback' not in text
    assert 'simulation stopped' not in text
    assert 'Error' not in text


def test_a_sim_time_disturbance_is_never_waited_for_in_vain(ros):
    # Like the disturbance node on sim time: it publishes at its clock's instants, never at sim time 0.
    executor, add = ros
    node = add(hardware(sim_time=True, lockstep=True, lockstep_timeout_s=60.0, clock_period_s=0.1))
    probe = add(Probe())
    probe.on_image = lambda msg: probe.ack.publish(Header(stamp=msg.header.stamp, frame_id='image'))
    sent = []

    def on_clock(msg):
        t = msg.clock.sec + msg.clock.nanosec * 1e-9
        if t > 0.0 and (not sent or t > sent[-1]):
            sent.append(t)
            base = base_motion_message(duration_s=0.5)
            base.header.stamp = msg.clock
            probe.base.publish(base)

    probe.create_subscription(Clock, '/clock', on_clock, RELIABLE)
    assert start(node) == ''
    spin_until(executor, lambda: node.loop.now() >= 2.0)
    node.trigger_deactivate()
    assert node.loop.base_wait.misses == 0
    assert node.loop.counters.lockstep_misses == {'image': 0, 'joint_states': 0}
    assert sent[0] < 0.05                # it answered a /clock the base wait published (not the 0.1 s one)


# -- the real-driver path (a fake device behind backend 'dynamixel') ----------------------------------
class DiagnosticsProbe(Node):
    def __init__(self):
        super().__init__('diagnostics_probe')
        self.statuses, self.joint_states, self.images = [], [], []
        self.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: self.statuses.extend(m.status), RELIABLE)
        self.create_subscription(JointState, '/pantilt/joint_states', self.joint_states.append, RELIABLE)
        self.create_subscription(Image, '/camera/image_raw', self.images.append, qos_profile_sensor_data)
        self.command = self.create_publisher(Float64MultiArray, '/pantilt/effort_command', RELIABLE)

    def send(self, data):
        self.command.publish(Float64MultiArray(data=[float(x) for x in data]))


def device_node(driver, **params):
    params = {'backend': 'dynamixel', 'joint_state_rate_hz': 200.0, 'diagnostics_period_s': 0.1,
              'safety.command_timeout_s': 60.0, **params}
    return HardwareNode(backend=fake_backend(lambda: driver),
                        parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_a_real_driver_is_driven_by_one_thread_at_the_joint_state_rate(ros):
    executor, add = ros
    driver = FakeDriver()
    node = add(device_node(driver))
    probe = add(DiagnosticsProbe())
    assert start(node) == ''
    spin_until(executor, lambda: len(probe.joint_states) >= 20)
    assert probe.images == []                                                # no camera from this path
    assert abs(stamp_s(probe.joint_states[-1]) - time.time()) < GUARD_S      # wall-clock stamps
    probe.send([2.0, -0.1])
    spin_until(executor, lambda: (0.5, -0.1) in driver.torques)              # safety: clipped to 0.5 N·m
    spin_until(executor, lambda: any(s.values for s in probe.statuses))
    status = probe.statuses[-1]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK and status.name == 'hardware: dynamixel'
    assert values['fake port'] == '/dev/fake' and values['driver_state'] == 'enabled'
    assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    names = [n for n in driver.names() if n != 'read_state']
    assert driver.torques[-1] == (0.0, 0.0) and names[-2:] == ['write_torque', 'disable']
    assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
    assert driver.names()[-1] == 'close' and node.driver is None
    owners = driver.threads()
    assert len(owners) == 1 and threading.get_ident() not in owners            # the executor's is this one
    for topic in ('/clock', '/sim/ground_truth', '/camera/image_raw'):               # the simulator's only
        assert probe.count_publishers(topic) == 0, topic


def test_a_driver_fault_is_named_recovered_and_drives_only_after_a_new_activate(ros, monkeypatch):
    monkeypatch.setattr(DeviceLoop, 'RECOVER_PERIOD_S', 0.05)
    executor, add = ros
    driver = FakeDriver()
    node = add(device_node(driver))
    probe = add(DiagnosticsProbe())
    assert start(node) == ''
    probe.send([0.1, 0.1])
    spin_until(executor, lambda: (0.1, 0.1) in driver.torques)
    driver.read_error = 'dynamixel: 3 consecutive failed cycles (time-out)'
    spin_until(executor, lambda: any(s.level == DiagnosticStatus.ERROR for s in probe.statuses))
    status = next(s for s in probe.statuses if s.level == DiagnosticStatus.ERROR)
    assert status.message == 'dynamixel: 3 consecutive failed cycles (time-out)'
    assert {kv.key: kv.value for kv in status.values}['fake port'] == '/dev/fake'
    spin_until(executor, lambda: driver.recover_calls >= 2)
    after = len(driver.torques)
    probe.send([0.2, 0.2])                                                   # commands keep coming
    spin_until(executor, lambda: driver.recover_calls >= 4)
    assert driver.torques[after - 1] == (0.0, 0.0) and all(t == (0.0, 0.0) for t in driver.torques[after:])
    assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    assert node.trigger_activate() != TransitionCallbackReturn.SUCCESS        # the fault persists
    assert not node.active and 'time-out' in node.activate_error
    driver.read_error = None
    driver.recover_result = True
    spin_until(executor, lambda: driver.state is DriverState.OPEN)
    probe.statuses.clear()
    spin_until(executor, lambda: probe.statuses and probe.statuses[-1].level == DiagnosticStatus.WARN)
    assert 'recovered' in probe.statuses[-1].message
    assert all(t == (0.0, 0.0) for t in driver.torques[after:])              # still nothing driven
    assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
    probe.send([0.3, 0.0])
    spin_until(executor, lambda: (0.3, 0.0) in driver.torques)


def test_a_failing_open_fails_configure_with_the_reason(ros):
    driver = FakeDriver()
    driver.open_error = 'dynamixel: no servo with ID 2 on /dev/ttyUSB0 at 1000000 baud'
    node = ros[1](device_node(driver))
    assert 'ID 2' in start(node)
    assert node.config is None and node.loop is None


def test_an_error_in_a_transition_powers_off_and_closes(ros):
    driver = FakeDriver()
    node = ros[1](device_node(driver))
    node.trigger_configure()

    def broken():
        raise RuntimeError('a bug in activate')

    node.loop.enable = broken
    node.trigger_activate()                                                  # on_activate raises: on_error
    assert driver.names()[-1] == 'close' and node.loop is None
    assert node.current_state.label == 'unconfigured'


def test_a_real_driver_needs_a_torque_limit(ros):
    node = ros[1](HardwareNode(backend=fake_backend(FakeDriver, torque_limit=None),
                               parameter_overrides=[Parameter('backend', value='dynamixel')]))
    assert 'safety.torque_limit' in start(node)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_zeroes_the_torque_then_disables_the_device(sig):
    script = Path(__file__).resolve().parent / 'fake_driver.py'
    code, text = signal_when_active([sys.executable, str(script), '--ros-args', '-p', 'backend:=dynamixel',
                                     '-p', 'joint_state_rate_hz:=200.0'], sig)
    assert code == 0, text
    assert 'Traceback' not in text
    calls = [line.split()[1] for line in text.splitlines()
             if line.startswith('fake: ') and 'read_state' not in line]
    assert calls[-3:] == ['write_torque', 'disable', 'close'], text
    assert [line for line in text.splitlines() if line.startswith('fake: write_torque')][-1] == \
        'fake: write_torque [0.0, 0.0]'


def test_the_sim_backend_runs_the_servo_rig_of_the_emulator(ros):
    from pantilt_hw.rigs import rig_by_name

    path = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'config' / 'rigs' / 'dynamixel-xm430.yaml'
    if not path.is_file():
        pytest.skip('not in the pantilt workspace')
    tree = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    rig = {f'rig.{k}': v for k, v in tree['rig'].items()}
    node = ros[1](hardware(**rig))
    config = build_config(node.parameter_values(), node.backend)
    assert config.driver.rig == rig_by_name('dynamixel-xm430')
    assert config.limits.torque_limit == pytest.approx(config.driver.rig.servo_torque_limit_nm)


def test_live_parameters_apply_at_once(ros):
    node = ros[1](hardware(sim_time=True))
    assert start(node) == ''
    results = node.set_parameters([Parameter('diagnostics_period_s', value=0.25),
                                   Parameter('safety.command_timeout_s', value=0.5),
                                   Parameter('real_time_factor', value=2.0),
                                   Parameter('camera.frame_rate_hz', value=20.0)])     # at the next configure
    assert all(r.successful for r in results)
    assert node._diagnostics_timer.timer_period_ns == 250_000_000
    assert node.safety.watchdog.timeout_s == 0.5 and node.loop.config.real_time_factor == 2.0
    assert node.loop.config.timing.frame_rate_hz == 10.0
