r"""The ``rig_emulator`` node: the rig on a serial port, for ``hardware`` on ``backend:=dynamixel``.

It stands in for a Dynamixel pan/tilt on a U2D2: two X-series servos answering Protocol 2.0 on a
pseudo-terminal (:class:`~pantilt_hw.emulator.bus.EmulatedBus`; ``--link`` puts a symlink to it where a
``dynamixel.port`` can name it), the mechanism they drive (:class:`~pantilt_hw.emulator.servo_rig.ServoRig`:
the plant of eq. 1 of ``plant.py``, the same object the ``sim`` backend steps), the camera on the tilt table
(``scene.py``) and the Stewart platform's motion under the base, on the wall clock:

- subscribes ``/stewart/base_motion`` (as the ``sim`` backend does);
- publishes ``/camera/image_raw`` + ``/camera/camera_info`` (sensor-data QoS, stamped with the exposure
  instant, as a camera driver does), ``/sim/ground_truth`` (the rig's truth at ``truth_rate_hz``) and
  ``/diagnostics`` (bus counters, servo states, faults);
- faults on request: the parameters ``fault.drop_fraction`` and ``fault.corrupt_fraction`` (settable while
  running), and the services ``~/vanish`` (std_srvs/SetBool: true closes the port as an unplugged adapter,
  false brings it back), ``~/stall`` (std_srvs/Trigger: the servos hear nothing for ``fault.stall_s``),
  ``~/hardware_error`` (Trigger: servo ``fault.servo_id`` latches the Hardware Error Status bits
  ``fault.hardware_error``, e.g. 32 = overload) and ``~/overheat`` (Trigger: its temperature goes above
  the limit).

The rig's constants are the ``rig.*`` and ``camera.*`` parameters of the ``sim`` backend (the same names,
the same validation; ``ros2_ws/config/rigs/dynamixel-xm430.yaml`` is the servo rig), so the two backends
run one rig. Command-line options (before ``--ros-args``)::

    ros2 run pantilt_hw rig_emulator --link /tmp/pantilt-bus --baud 1000000 --ids 1 2 \
        --ros-args --params-file ros2_ws/config/rigs/dynamixel-xm430.yaml
"""

from __future__ import annotations

import argparse
import gc
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pantilt_runtime.main import run_node
from pantilt_runtime.parameters import ParameterRefusals, ParameterSpec, declare_parameters
from pantilt_runtime.realtime import declare_thread_priority, rank_fifo_threads
from pantilt_runtime.this_thread import name_this_thread
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from pantilt_hw.base_motion import trajectory_samples
from pantilt_hw.drivers import sim
from pantilt_hw.dynamixel.control_table import BAUD_RATE_CODES, HardwareError, model_by_name
from pantilt_hw.emulator.bus import EmulatedBus
from pantilt_hw.emulator.servo import EmulatedServo
from pantilt_hw.emulator.servo_rig import ServoMounting, ServoRig
from pantilt_hw.hardware_topics import camera_info
from pantilt_hw.rig import GROUND_TRUTH_NAMES, Frame, GroundTruth, SimulatedRig
from pantilt_runtime import cdr

__all__ = ['RigEmulatorNode', 'main', 'parse_options']

#: Python's GIL switch interval in the emulator's process, s (CPython's default is 0.005).
GIL_SWITCH_INTERVAL_S = 0.0005
PHYSICS_BELOW_BUS = 1     # SCHED_FIFO steps of the physics thread below the bus thread
OTHERS_BELOW_BUS = 2      # ... of every other thread (executor, DDS)

#: The sim backend's parameters that describe the rig (the rest are the simulator's time keeping).
RIG_PARAMETER_PREFIXES = ('rig.', 'camera.')
RIG_PARAMETER_NAMES = ('seed', 'frame_id', 'integration_step_s')

#: The emulator's own parameters: (name, default, description, (min, max) or None, read_only).
EMULATOR_PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None, bool], ...] = (
    ('truth_rate_hz', 200.0, '/sim/ground_truth rate, Hz', (10.0, 2000.0), True),
    ('zero_position_lsb', [2048, 2048], 'Present Position at joint angle 0 [pan, tilt], LSB', None, True),
    ('direction', [1, 1], 'joint angle = direction · (position − zero) · 2π/4096 [pan, tilt], ±1', None,
     True),
    ('torque_constant_nm_per_a', Parameter.Type.DOUBLE_ARRAY,
     "the rig's true K_t [pan, tilt], N·m/A (unset = the model's datasheet value)", None, True),
    ('fault.drop_fraction', 0.0, 'share of instructions left unanswered, 1', (0.0, 1.0), False),
    ('fault.corrupt_fraction', 0.0, 'share of replies with a corrupted byte (CRC error), 1', (0.0, 1.0),
     False),
    ('fault.stall_s', 0.5, '~/stall: how long the servos hear nothing, s', (0.0, 600.0), False),
    ('fault.servo_id', 1, 'the servo ~/hardware_error and ~/overheat act on', (0, 252), False),
    ('fault.hardware_error', int(HardwareError.OVERLOAD),
     'Hardware Error Status bits ~/hardware_error latches (1 voltage, 4 heat, 8 encoder, 16 shock, '
     '32 overload)',
     (1, 63), False),
)


def parse_options(argv: Sequence[str]) -> argparse.Namespace:
    """The command-line options (``--ros-args`` and what follows it excluded).

    Raises:
        SystemExit: ``--help``, or an invalid option (argparse prints one line and exits 2).
    """
    parser = argparse.ArgumentParser(
        prog='rig_emulator', description='An emulated Dynamixel pan/tilt rig (two X-series servos in current '
        'control on a pseudo-terminal, their mechanism, its camera and the base motion).')
    parser.add_argument('--link',
                        help='make this path a symlink to the bus pseudo-terminal (e.g. /tmp/pantilt-bus)')
    parser.add_argument('--baud', type=int, default=1_000_000, choices=sorted(BAUD_RATE_CODES.values()),
                        metavar='B', help='bus rate, bit/s (the servos\' Baud Rate; default 1000000)')
    parser.add_argument('--ids', type=int, nargs=2, default=(1, 2), metavar=('PAN', 'TILT'),
                        help='servo IDs [pan, tilt] (default 1 2)')
    parser.add_argument('--model', default='XM430-W350', help='servo model (default XM430-W350)')
    parser.add_argument('--return-delay-us', type=int, default=500, help="the servos' Return Delay Time at "
                        'power-on, µs (the factory default 500)')
    parser.add_argument('--usb-latency-ms', type=float, default=0.0,
                        help='added to every reply, as a USB adapter latency timer, ms (default 0)')
    parser.add_argument('--drop', type=float, default=None, help='fault.drop_fraction at start')
    parser.add_argument('--corrupt', type=float, default=None, help='fault.corrupt_fraction at start')
    options = parser.parse_args(list(argv))
    try:
        model_by_name(options.model)
    except ValueError as exc:
        parser.error(str(exc))
    if options.ids[0] == options.ids[1] or not all(0 <= i <= 252 for i in options.ids):
        parser.error(f'--ids: two different IDs 0-252 expected, got {options.ids}')
    if not 0 <= options.return_delay_us <= 508 or options.return_delay_us % 2:
        parser.error(f'--return-delay-us: an even number 0-508 expected, got {options.return_delay_us}')
    return options


class _GcPauses:
    """The longest pause of Python's garbage collector in this process since the last ``take``, s.

    A collection holds the GIL: while it runs the bus thread cannot answer, so a long one would show as a
    late reply on the bus (``gc_pause_max_ms`` on /diagnostics; 0.5-2.4 ms measured in a graph run).
    """

    def __init__(self) -> None:
        """Start timing every collection."""
        self.longest_s = 0.0
        self.collections = 0
        self._start = 0.0
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict[str, int]) -> None:
        now = time.perf_counter()
        if phase == 'start':
            self._start = now
        else:
            self.collections += 1
            self.longest_s = max(self.longest_s, now - self._start)

    def take(self) -> float:
        """The longest pause since the last call, s (and reset it)."""
        longest, self.longest_s = self.longest_s, 0.0
        return longest


class RigEmulatorNode(ParameterRefusals, Node):
    """The ``rig_emulator`` node (see the module docstring).

    Args:
        options: the command-line options (:func:`parse_options`).

    Raises:
        ValueError: a rig or camera parameter the simulator refuses ("<parameter>: reason").
    """

    def __init__(self, options: argparse.Namespace, **kwargs: Any) -> None:
        """Declare the parameters, open the bus, start the physics."""
        super().__init__('rig_emulator', **kwargs)
        declare_thread_priority(self)
        rows = [row for row in sim.PARAMETERS
                if row[0].startswith(RIG_PARAMETER_PREFIXES) or row[0] in RIG_PARAMETER_NAMES]
        declare_parameters(self, [ParameterSpec(*row) for row in (*rows, *EMULATOR_PARAMETERS)])
        values = {row[0]: row[1] for row in sim.PARAMETERS}
        for name, *_ in rows:
            values[name] = self._value(name)
        truth_rate = self.get_parameter('truth_rate_hz').value
        values['joint_state_rate_hz'] = truth_rate
        for name in ('camera.principal_point', 'camera.occlusions'):
            if values[name] is not None and not isinstance(values[name], list):
                values[name] = list(values[name])
        self.config = sim.SimConfig.from_parameters(values)
        kt = self._value('torque_constant_nm_per_a')
        mounting = ServoMounting(
            ids=tuple(options.ids), direction=tuple(self.get_parameter('direction').value),
            zero_position_lsb=tuple(self.get_parameter('zero_position_lsb').value),
            torque_constant_nm_per_a=None if kt is None else tuple(kt))
        cfg = self.config
        rig = SimulatedRig(cfg.rig, cfg.camera, cfg.timing, seed=cfg.seed, sample_rate_hz=truth_rate,
                           integration_step_s=min(cfg.integration_step_s, 1.0 / truth_rate))
        baud_code = {v: k for k, v in BAUD_RATE_CODES.items()}[options.baud]
        servos = [EmulatedServo(i, options.model, baud_code=baud_code,
                                return_delay=options.return_delay_us // 2) for i in options.ids]
        self.bus = EmulatedBus(servos, baud_rate=options.baud, link=options.link,
                               usb_latency_s=options.usb_latency_ms * 1e-3, seed=cfg.seed)
        self.servo_rig = ServoRig(rig, self.bus.servos, mounting)
        if options.drop is not None:
            self.set_parameters([Parameter('fault.drop_fraction', value=float(options.drop))])
        if options.corrupt is not None:
            self.set_parameters([Parameter('fault.corrupt_fraction', value=float(options.corrupt))])
        self._apply_faults(self.get_parameter('fault.drop_fraction').value,
                           self.get_parameter('fault.corrupt_fraction').value)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.frames = 0
        self.truths = 0
        self.base_msgs = 0
        self.base_dropped = 0
        self._epoch_s = time.time()      # set again when the physics starts (below)
        self._camera_info = camera_info(cfg)
        self._create_entities()
        self.gc_pauses = _GcPauses()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='pantilt_rig', daemon=True)
        # rig time 0 is the wall-clock instant the physics starts (``_anchor``): stamps (images, truth) and
        # the base motion's times are on it (an epoch taken before the entities were made was early)
        self._epoch_s = time.time()
        self._thread.start()
        link = f' (link {options.link})' if options.link else ''
        self.get_logger().info(
            f'bus on {self.bus.port_name}{link} at {options.baud} baud: {options.model} ID '
            f'{options.ids[0]} (pan), ID {options.ids[1]} (tilt); camera '
            f'{cfg.camera.width}x{cfg.camera.height} '
            f'at {cfg.timing.frame_rate_hz:g} Hz')

    def _rank_threads(self) -> None:
        """Under SCHED_FIFO: the bus thread above the physics thread, both above the rest (executor, DDS).

        At one priority a busy physics thread (catching up) or executor kept the bus thread off both cores
        for 5-150 ms at a time: 42-44 replies late in 3 of 5 HIL starts, a latched bus fault each time
        (``bus_late`` on ``/diagnostics``; docs/hardware.md).
        """
        self.destroy_timer(self._rank_timer)
        below = {self.bus.thread_native_id: 0, self._thread.native_id: PHYSICS_BELOW_BUS}
        top = rank_fifo_threads(below, others_below=OTHERS_BELOW_BUS)
        if top is not None:
            self.get_logger().info(
                f'SCHED_FIFO: bus thread {top}, physics {top - PHYSICS_BELOW_BUS}, '
                f'executor and DDS {top - OTHERS_BELOW_BUS}')

    def _value(self, name: str) -> Any:
        """A parameter's value, None when unset."""
        try:
            p = self.get_parameter(name)
        except ParameterUninitializedException:
            return None
        return None if p.type_ is Parameter.Type.NOT_SET else p.value

    # -- ROS entities -------------------------------------------------------------------------------
    def _create_entities(self) -> None:
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_image = self.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
        self.pub_camera_info = self.create_publisher(CameraInfo, '/camera/camera_info',
                                                     qos_profile_sensor_data)
        self.pub_truth = self.create_publisher(
            JointState, '/sim/ground_truth', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', reliable)
        self.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion', self._on_base_motion,
                                 reliable, raw=True)
        self.create_service(SetBool, '~/vanish', self._on_vanish)
        self.create_service(Trigger, '~/stall', self._on_stall)
        self.create_service(Trigger, '~/hardware_error', self._on_hardware_error)
        self.create_service(Trigger, '~/overheat', self._on_overheat)
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # once spinning (run_node has put every thread under thread_priority by then): rank the threads
        self._rank_timer = self.create_timer(0.0, self._rank_threads,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- physics thread -----------------------------------------------------------------------------
    def _run(self) -> None:
        name_this_thread()
        try:
            self.servo_rig.run(self, self._stop, on_start=self._anchor)
        except Exception as exc:  # reported: the rig stops, the bus keeps answering with torque as it was
            if not self._stop.is_set() and self.context.ok():
                self.get_logger().error(f'rig stopped: {type(exc).__name__}: {exc}')

    def _anchor(self) -> None:
        self._epoch_s = time.time()      # the wall-clock instant of rig time 0 (the physics' pacer anchor)

    def _stamp(self, t: float) -> tuple[int, int]:
        ns = round((self._epoch_s + t) * 1e9)
        return ns // 1_000_000_000, ns % 1_000_000_000

    def frame(self, frame: Frame) -> None:
        """Publish a delivered camera frame, stamped with its exposure instant (RigOutputs)."""
        sec, nanosec = self._stamp(frame.exposure_s)
        cam = self.config.camera
        self.pub_image.publish(cdr.image(sec, nanosec, self.config.frame_id, cam.height, cam.width, 'mono8',
                                         False, cam.width, frame.data))
        self._camera_info.header.stamp.sec, self._camera_info.header.stamp.nanosec = sec, nanosec
        self.pub_camera_info.publish(self._camera_info)
        self.frames += 1

    def ground_truth(self, truth: GroundTruth) -> None:
        """Publish the rig's truth (RigOutputs)."""
        sec, nanosec = self._stamp(truth.stamp_s)
        self.pub_truth.publish(cdr.joint_state(sec, nanosec, '', GROUND_TRUTH_NAMES, truth.positions(),
                                               truth.velocities(), ()))
        self.truths += 1

    # -- callbacks (executor thread) ----------------------------------------------------------------
    def _on_base_motion(self, data: bytes) -> None:
        try:
            samples = trajectory_samples(data, self._epoch_s)
        except ValueError as exc:
            self.base_dropped += 1
            self.get_logger().warning(f'base motion dropped: {exc}', throttle_duration_sec=1.0)
            return
        with self.servo_rig.lock:
            for sample in samples:
                self.servo_rig.rig.add_base_sample(*sample)
        self.base_msgs += 1

    def _apply_faults(self, drop: float, corrupt: float) -> None:
        self.bus.drop_fraction = drop
        self.bus.corrupt_fraction = corrupt

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = {p.name: p.value for p in params}
        if 'fault.drop_fraction' in values or 'fault.corrupt_fraction' in values:
            self._apply_faults(values.get('fault.drop_fraction', self.bus.drop_fraction),
                               values.get('fault.corrupt_fraction', self.bus.corrupt_fraction))
            self.get_logger().warning(f'faults: drop {self.bus.drop_fraction:g}, corrupt '
                                      f'{self.bus.corrupt_fraction:g}')
        return SetParametersResult(successful=True)

    def _on_vanish(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        if request.data:
            self.bus.vanish()
            response.message = 'port closed (unplugged)'
        else:
            self.bus.reappear()
            response.message = f'port back at {self.bus.port_name}'
        self.get_logger().warning(f'fault: {response.message}')
        response.success = True
        return response

    def _on_stall(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        seconds = self.get_parameter('fault.stall_s').value
        self.bus.stall(seconds)
        response.success, response.message = True, f'servos deaf for {seconds:g} s'
        self.get_logger().warning(f'fault: {response.message}')
        return response

    def _servo_fault(self, response: Trigger.Response, act: Any, what: str) -> Trigger.Response:
        servo_id = self.get_parameter('fault.servo_id').value
        if servo_id not in self.bus.servos:
            response.success = False
            response.message = f'no servo with ID {servo_id} (have {sorted(self.bus.servos)})'
            return response
        act(servo_id)
        response.success, response.message = True, f'servo {servo_id}: {what}'
        self.get_logger().warning(f'fault: {response.message}')
        return response

    def _on_hardware_error(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        flags = HardwareError(self.get_parameter('fault.hardware_error').value)
        return self._servo_fault(response, lambda i: self.bus.raise_hardware_error(i, flags),
                                 f'hardware error {flags!r}')

    def _on_overheat(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._servo_fault(response, lambda i: self.bus.set_temperature(i, 90), 'temperature 90 °C')

    def _publish_diagnostics(self) -> None:
        counters = self.bus.counters()
        values: dict[str, Any] = {
            'port': self.bus.port_name, 'baud_rate': self.bus.baud_rate, 'vanished': self.bus.vanished,
            'frames_published': self.frames, 'truth_published': self.truths,
            'base_motion_msgs': self.base_msgs,
            'base_motion_dropped': self.base_dropped, 'rig_time_s': round(self.servo_rig.rig.time, 3),
            'pacing_overruns': self.servo_rig.pacer.overruns if self.servo_rig.pacer else 0,
            'gc_collections': self.gc_pauses.collections,
            'gc_pause_max_ms': round(self.gc_pauses.take() * 1e3, 3),
            **{f'bus_{k}': v for k, v in vars(counters).items()}}
        for k, (axis, servo) in enumerate(zip(('pan', 'tilt'), self.servo_rig.servos)):
            values[f'{axis}_torque_enabled'] = servo.torque_enabled
            values[f'{axis}_watchdog_tripped'] = servo.watchdog_tripped_now
            values[f'{axis}_hardware_error'] = servo.hardware_error
            values[f'{axis}_torque_nm'] = round(float(self.servo_rig.torque[k]), 5)
        status = DiagnosticStatus(name=f'{self.get_name()}: emulated bus', hardware_id=self.bus.port_name,
                                  level=DiagnosticStatus.OK,
                                  message='vanished' if self.bus.vanished else 'ok')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diagnostics.publish(array)

    def destroy_node(self) -> None:
        """Stop the physics, close the bus (and its link), then the node."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self.bus.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the rig emulator (``ros2 run pantilt_hw rig_emulator [options] [--ros-args ...]``)."""
    argv = list(sys.argv if args is None else args)
    # three threads share the GIL (bus replies, physics, executor): switch often, or a reply waits for a
    # switch interval (5 ms by default) while the physics thread runs
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    options = parse_options(remove_ros_args(argv)[1:])
    return run_node(lambda: RigEmulatorNode(options), argv, name='rig_emulator', what='cannot start',
                    config_errors=(ValueError, OSError))


if __name__ == '__main__':
    sys.exit(main())
