"""The pan/tilt hardware node: motor torque in, RVDT angles out, behind a lifecycle.

Lifecycle: *configure* builds the configuration from the parameters, opens the backend and starts
publishing state; *activate* enables the motors; *deactivate* writes zero torque, disables the motors and
keeps publishing state; *cleanup* closes the backend. The motors are never powered while inactive.
With ``autostart`` (default) the node configures and activates itself so that ``ros2 run`` just works.

Backend ``sim`` (the only one so far): the rig of eq. 1 (``pantilt_hw.plant``), the camera
(``pantilt_hw.scene``) and the base motion from ``/stewart/base_motion``, integrated exactly between
events by a dedicated simulation thread (the executor thread services subscriptions meanwhile):

- ``sim_time`` false: the simulation is paced by the wall clock (real time), stamps are wall time.
- ``sim_time`` true: the node owns time. It publishes ``/clock`` every ``clock_period_s`` of sim time and
  runs as fast as it can (or at ``real_time_factor`` when > 0). With ``lockstep`` it waits, after each
  image (and each joint-state sample with ``lockstep_joint_states``), for the controller's
  ``/control/processed`` ack with that stamp, or ``lockstep_timeout_s`` (counted as a miss), and (with
  ``lockstep_base_motion``) for the base motion to cover each sampled instant; a base-motion wait that
  times out marks the base motion stalled (no more waits) until the next message arrives. Commands are
  applied from the sim instant at which they arrive; the watchdog runs on sim time.

Topics: subscribes ``/pantilt/effort_command`` (Float64MultiArray [pan, tilt], N·m),
``/stewart/base_motion``, ``/control/processed``; publishes ``/pantilt/joint_states``,
``/camera/image_raw`` + ``/camera/camera_info`` (sensor-data QoS), ``/sim/ground_truth``, ``/clock``
(sim_time), ``/diagnostics``.
"""

from __future__ import annotations

import heapq
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pantilt_runtime.allocator import keep_large_buffers
from pantilt_runtime.executor import LowLatencyExecutor
from pantilt_runtime.realtime import configure_sched_fifo, declare_thread_priority, process_thread_priority
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from pantilt_hw.camera_timing import CameraTiming
from pantilt_hw.drivers import BACKENDS, DriverError
from pantilt_hw.drivers.sim import GROUND_TRUTH_NAMES, BaseCoverage, SimDriver, yaw_pitch_from_quaternion
from pantilt_hw.plant import RigParameters
from pantilt_hw.safety import JOINT_NAMES, SafetyLayer, SafetyLimits, WatchdogEvent
from pantilt_hw.scene import CameraParameters
from pantilt_runtime import cdr, trace

#: Longest lock-step wait for the base motion at sim time 0 (wall), s: see ``HardwareNode._wait_base``.
BASE_WAIT_AT_ZERO_S = 1.0
#: Longest the main loop blocks in the executor: the delay between a signal and the start of the stop, s.
SPIN_PERIOD_S = 0.1


#: Python's GIL switch interval in this process, s (CPython's default is 0.005). The simulation thread waits
#: for lock-step acks that the executor thread receives: woken, it waits for the GIL until the executor
#: thread blocks or this interval ends. 0.5 ms cut the image ack wait from 9.8 to 6.7 ms and the joint-state
#: one from 1.27 to 1.09 ms (median, docs/latency.md).
GIL_SWITCH_INTERVAL_S = 0.0005


def make_executor() -> LowLatencyExecutor:
    """The executor the node spins in (pantilt_runtime's; rclpy's EventsExecutor stalled the graph)."""
    return LowLatencyExecutor()


# (name, default or Parameter.Type for "unset", description, (min, max) or None, read_only)
_PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None, bool], ...] = (
    ('backend', 'sim', f'driver backend, one of {BACKENDS}', None, True),
    ('autostart', True, 'configure and activate at start', None, True),
    ('seed', 0, 'seed of the simulated noises (RVDT, image, jitter)', (0, 2**31 - 1), False),
    ('sim_time', False, 'sim: own the time and publish /clock (else run on the wall clock)', None, False),
    ('lockstep', False, 'sim_time: wait for /control/processed after each image', None, False),
    ('lockstep_joint_states', False, 'lockstep: also wait after each joint-state sample', None, False),
    ('lockstep_base_motion', True, 'lockstep: also wait until the base motion covers each sampled instant '
     '(a wait that times out marks it stalled until the next message)', None, False),
    ('lockstep_timeout_s', 1.0, 'longest wait for a lock-step ack (wall time), s', (0.001, 60.0), False),
    ('clock_period_s', 0.01, 'sim_time: /clock at least this often in sim time, s', (1e-4, 0.1), False),
    ('real_time_factor', 0.0, 'sim_time: pace at this multiple of real time (0 = as fast as possible)',
     (0.0, 1000.0), False),
    ('integration_step_s', 0.001, 'longest integration step (exact ZOH; bounds command/limit latency), s',
     (1e-5, 0.01), False),
    ('joint_state_rate_hz', 100.0, 'joint-state and ground-truth rate, Hz', (100.0, 2000.0), False),
    ('diagnostics_period_s', 1.0, '/diagnostics period (wall time), s', (0.1, 60.0), False),
    ('frame_id', 'camera_optical_frame', 'frame_id of the images and camera info', None, False),
    # rig (pantilt_hw.plant.RigParameters)
    ('rig.m', [2132.0, 79100.0], '1/inertia [pan, tilt], rad/s² per N·m', None, False),
    ('rig.friction', 0.5, 'viscous friction b on the joint rate, 1/s', (0.0, 100.0), False),
    ('rig.actuator_lag_s', 0.01, 'first-order torque lag time constant, s (0 = none)', (0.0, 1.0), False),
    ('rig.dac_bits', 12, 'D/A converter resolution, bits (0 = ideal)', (0, 32), False),
    ('rig.accel_full_scale', 20.0, 'D/A full scale as camera acceleration, rad/s²', (1e-6, 1e6), False),
    ('rig.coupling_base', 0.15, 'c_d: base cross-coupling', (-0.99, 0.99), False),
    ('rig.coupling_actuator', 0.10, 'c_u: actuator cross-coupling', (-0.99, 0.99), False),
    ('rig.rvdt_noise_rad', 0.0, 'RVDT angle noise std, rad', (0.0, 1.0), False),
    ('rig.rvdt_resolution_rad', 0.0, 'RVDT angle quantum, rad (0 = ideal)', (0.0, 1.0), False),
    # camera (pantilt_hw.scene.CameraParameters, pantilt_hw.camera_timing.CameraTiming)
    ('camera.width', 640, 'image width, px', (8, 8192), False),
    ('camera.height', 480, 'image height, px', (8, 8192), False),
    ('camera.focal_px', 800.0, 'focal length λ, px', (1.0, 1e5), False),
    ('camera.principal_point', Parameter.Type.DOUBLE_ARRAY, '[c_x, c_y], px (unset = image centre)', None,
     False),
    ('camera.target_distance_m', 2.0, 'distance to the target screen, m', (0.01, 1000.0), False),
    ('camera.target_radius_m', 0.05, 'radius of the dark disc, m', (1e-4, 100.0), False),
    ('camera.background_level', 235, 'screen gray level', (0, 255), False),
    ('camera.target_level', 20, 'disc gray level', (0, 255), False),
    ('camera.noise_std', 8.0, 'Gaussian pixel noise std, gray levels', (0.0, 100.0), False),
    ('camera.position_jitter_px', 0.05, 'per-frame Gaussian jitter of the target image, px per axis',
     (0.0, 10.0), False),
    ('camera.frame_rate_hz', 10.0, 'exposures per second, Hz', (0.1, 1000.0), False),
    ('camera.delay_frames', 1, 'delivery delay, frame periods', (0, 100), False),
    ('camera.extra_delay_s', 0.0, 'extra delivery delay, s', (0.0, 10.0), False),
    ('camera.jitter_s', 0.0, 'uniform delivery jitter [0, jitter_s], s', (0.0, 10.0), False),
    ('camera.occlusions', Parameter.Type.DOUBLE_ARRAY,
     'occlusion windows as flat pairs [start_s, end_s, ...] (unset = none)', None, False),
    ('camera.target_offset', [0.0, 0.0], 'target direction [yaw, pitch], rad', None, False),
    ('camera.target_motion_amplitude', [0.0, 0.0], 'sinusoidal target motion [yaw, pitch], rad', None,
     False),
    ('camera.target_motion_frequency_hz', 0.0, 'frequency of the target motion, Hz', (0.0, 100.0), False),
    # safety (pantilt_hw.safety.SafetyLimits)
    ('safety.torque_limit', Parameter.Type.DOUBLE_ARRAY,
     'torque limit [pan, tilt], N·m (unset = the D/A full scale)', None, False),
    ('safety.position_min', [-0.6, -0.6], 'lower travel limit [pan, tilt], rad', None, False),
    ('safety.position_max', [0.6, 0.6], 'upper travel limit [pan, tilt], rad', None, False),
    ('safety.command_timeout_s', 0.3, 'command age that trips the watchdog, s', (1e-3, 60.0), False),
)

#: Parameters applied while configured; all others take effect at the next configure.
LIVE_PARAMETERS = frozenset({
    'lockstep_timeout_s', 'real_time_factor', 'diagnostics_period_s', 'safety.torque_limit',
    'safety.position_min', 'safety.position_max', 'safety.command_timeout_s'})


class ConfigError(ValueError):
    """A set of parameter values that cannot configure the node."""


@dataclass(frozen=True)
class HardwareConfig:
    """Everything the node needs, validated (built by :func:`build_config`)."""

    backend: str
    seed: int
    sim_time: bool
    lockstep: bool
    lockstep_joint_states: bool
    lockstep_base_motion: bool
    lockstep_timeout_s: float
    clock_period_s: float
    real_time_factor: float
    integration_step_s: float
    joint_state_rate_hz: float
    diagnostics_period_s: float
    frame_id: str
    rig: RigParameters
    camera: CameraParameters
    timing: CameraTiming
    limits: SafetyLimits = field(repr=False)


def _pairs(flat: list[float] | None, name: str) -> tuple[tuple[float, float], ...]:
    if not flat:
        return ()
    if len(flat) % 2:
        raise ConfigError(f'{name}: flat pairs [start_s, end_s, ...] expected, got {len(flat)} values')
    return tuple((float(flat[i]), float(flat[i + 1])) for i in range(0, len(flat), 2))


def build_config(values: Mapping[str, Any]) -> HardwareConfig:
    """Validate parameter values (name → value; None = unset) into a :class:`HardwareConfig`.

    Raises:
        ConfigError: an inconsistent or invalid value, with the parameter's name.
    """
    v = values
    if v['backend'] not in BACKENDS:
        raise ConfigError(f"backend: unknown backend {v['backend']!r}, expected one of {BACKENDS}")
    if v['lockstep'] and not v['sim_time']:
        raise ConfigError('lockstep: needs sim_time true (lock-step is a simulation-time mode)')
    try:
        rig = RigParameters(
            m=tuple(v['rig.m']), friction=v['rig.friction'], actuator_lag_s=v['rig.actuator_lag_s'],
            dac_bits=v['rig.dac_bits'], accel_full_scale=v['rig.accel_full_scale'],
            coupling_base=v['rig.coupling_base'], coupling_actuator=v['rig.coupling_actuator'],
            rvdt_noise_rad=v['rig.rvdt_noise_rad'], rvdt_resolution_rad=v['rig.rvdt_resolution_rad'])
    except ValueError as exc:
        raise ConfigError(f'rig.{exc}') from None
    try:
        pp = v['camera.principal_point']
        camera = CameraParameters(
            width=v['camera.width'], height=v['camera.height'], focal_px=v['camera.focal_px'],
            principal_point=tuple(pp) if pp else None, target_distance_m=v['camera.target_distance_m'],
            target_radius_m=v['camera.target_radius_m'], background_level=v['camera.background_level'],
            target_level=v['camera.target_level'], noise_std=v['camera.noise_std'],
            position_jitter_px=v['camera.position_jitter_px'])
        timing = CameraTiming(
            frame_rate_hz=v['camera.frame_rate_hz'], delay_frames=v['camera.delay_frames'],
            extra_delay_s=v['camera.extra_delay_s'], jitter_s=v['camera.jitter_s'],
            occlusions=_pairs(v['camera.occlusions'], 'occlusions'),
            target_offset=tuple(v['camera.target_offset']),
            target_motion_amplitude=tuple(v['camera.target_motion_amplitude']),
            target_motion_frequency_hz=v['camera.target_motion_frequency_hz'])
    except ValueError as exc:
        raise ConfigError(f'camera.{exc}') from None
    try:
        torque_limit = v['safety.torque_limit']
        limits = SafetyLimits(
            torque_limit=tuple(torque_limit) if torque_limit else tuple(rig.torque_full_scale),
            position_min=tuple(v['safety.position_min']), position_max=tuple(v['safety.position_max']),
            command_timeout_s=v['safety.command_timeout_s'])
    except ValueError as exc:
        raise ConfigError(f'safety.{exc}') from None
    js_period = 1.0 / v['joint_state_rate_hz']
    if v['integration_step_s'] > js_period:
        raise ConfigError(f"integration_step_s: must not exceed the joint-state period {js_period} s, "
                          f"got {v['integration_step_s']}")
    return HardwareConfig(
        backend=v['backend'], seed=v['seed'], sim_time=v['sim_time'], lockstep=v['lockstep'],
        lockstep_joint_states=v['lockstep_joint_states'], lockstep_base_motion=v['lockstep_base_motion'],
        lockstep_timeout_s=v['lockstep_timeout_s'],
        clock_period_s=v['clock_period_s'], real_time_factor=v['real_time_factor'],
        integration_step_s=v['integration_step_s'], joint_state_rate_hz=v['joint_state_rate_hz'],
        diagnostics_period_s=v['diagnostics_period_s'], frame_id=v['frame_id'], rig=rig, camera=camera,
        timing=timing, limits=limits)


def _stamp(t: float) -> TimeMsg:
    ns = round(t * 1e9)
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _stamp_ns(stamp: TimeMsg) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@dataclass
class _Counters:
    joint_states: int = 0
    images: int = 0
    clock: int = 0
    base_motion_msgs: int = 0
    base_motion_dropped: int = 0
    acks: int = 0
    acks_dropped: int = 0
    acks_stale: int = 0
    lockstep_misses: dict[str, int] = field(default_factory=lambda: {'image': 0, 'joint_states': 0})
    base_motion_misses: int = 0
    pacing_overruns: int = 0


#: A floor above every stamp: acks of a kind nothing waits for are never kept.
NEVER_NS = 2**63 - 1
ACK_KINDS = ('image', 'joint_states')


class LockstepAcks:
    """The lock-step acks received and not yet waited for (thread-safe).

    Only acks that can still be waited for are kept: per kind, an ack whose stamp is below that kind's
    *floor* (the oldest stamp the simulation may still wait for) is dropped on arrival and pruned when the
    floor rises. Acks of a kind the simulation never waits for (floor ``NEVER_NS``, e.g. joint states
    without ``lockstep_joint_states``) are never stored, so they cannot pile up; an ack with an empty
    ``frame_id`` counts for either kind.
    """

    def __init__(self) -> None:
        """No acks; both floors at ``NEVER_NS`` until ``reset``."""
        self._cond = threading.Condition()
        self._acks: set[tuple[str, int]] = set()
        self._floor = dict.fromkeys(ACK_KINDS, NEVER_NS)
        self._stopped = False

    def __len__(self) -> int:
        """Number of acks kept."""
        with self._cond:
            return len(self._acks)

    def reset(self, image: bool, joint_states: bool) -> None:
        """Forget every ack; wait for images / joint states (floor 0) or never (``NEVER_NS``)."""
        with self._cond:
            self._acks.clear()
            self._floor = {'image': 0 if image else NEVER_NS, 'joint_states': 0 if joint_states else NEVER_NS}
            self._stopped = False

    def _stale(self, kind: str, stamp_ns: int) -> bool:
        if kind:
            return stamp_ns < self._floor[kind]
        return stamp_ns < min(self._floor.values())

    def add(self, kind: str, stamp_ns: int) -> bool:
        """Record an ack (kind ``image``, ``joint_states`` or ``''``); False when it was stale (dropped)."""
        with self._cond:
            if self._stale(kind, stamp_ns):
                return False
            self._acks.add((kind, stamp_ns))
            self._cond.notify_all()
            return True

    def set_floor(self, kind: str, stamp_ns: int) -> None:
        """Nothing older than ``stamp_ns`` of ``kind`` will be waited for: prune what is below."""
        with self._cond:
            self._floor[kind] = stamp_ns
            self._acks = {key for key in self._acks if not self._stale(*key)}

    def wait(self, kind: str, stamp_ns: int, timeout_s: float) -> bool:
        """Wait for the ack of ``kind`` at ``stamp_ns`` (consumed), at most ``timeout_s``; False on timeout.

        Returns at once (True) after ``stop``.
        """
        keys = ((kind, stamp_ns), ('', stamp_ns))
        with self._cond:
            ok = self._cond.wait_for(lambda: self._stopped or any(k in self._acks for k in keys), timeout_s)
            for k in keys:
                self._acks.discard(k)
            return ok

    def stop(self) -> None:
        """Release a waiting simulation thread (shutting down)."""
        with self._cond:
            self._stopped = True
            self._cond.notify_all()


class HardwareNode(LifecycleNode):
    """The ``hardware`` lifecycle node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters; nothing is opened before *configure*."""
        super().__init__('hardware', **kwargs)
        self._trace = trace.recorder(self.get_name())   # None unless PANTILT_TRACE_DIR is set
        declare_thread_priority(self)
        for name, default, description, bounds, read_only in _PARAMETERS:
            descriptor = ParameterDescriptor(description=description, read_only=read_only)
            if bounds is not None:
                if isinstance(default, int) and not isinstance(default, bool):
                    descriptor.integer_range = [
                        IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]), step=1)]
                else:
                    descriptor.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]),
                                                                          to_value=float(bounds[1]))]
            if isinstance(default, Parameter.Type):
                descriptor.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            self.declare_parameter(name, default, descriptor)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.config: HardwareConfig | None = None
        self.driver: SimDriver | None = None
        self.safety: SafetyLayer | None = None
        self.counters = _Counters()
        self.active = False
        self._lock = threading.Lock()               # driver, safety, sim time
        self.acks = LockstepAcks()
        self._base_cond = threading.Condition()
        self._base_stalled = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._entities: list[Any] = []
        self._t = 0.0
        self._clock_t = -math.inf
        self._wall_epoch_ns = 0
        self._base_coverage = BaseCoverage.NONE
        self._rtf = math.nan
        self._diag_mark: tuple[float, float] | None = None
        self._sim_error: str | None = None
        self.configure_error = ''

    # -- parameters ---------------------------------------------------------------------------------
    def parameter_values(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Current parameter values (None = unset), with ``overrides`` applied."""
        values = {}
        for name, *_ in _PARAMETERS:
            try:
                p = self.get_parameter(name)
            except ParameterUninitializedException:
                values[name] = None
                continue
            values[name] = None if p.type_ is Parameter.Type.NOT_SET else p.value
        values.update(overrides or {})
        for name in ('rig.m', 'camera.principal_point', 'camera.occlusions', 'camera.target_offset',
                     'camera.target_motion_amplitude', 'safety.torque_limit', 'safety.position_min',
                     'safety.position_max'):
            if values[name] is not None:
                values[name] = [float(x) for x in values[name]]
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        overrides = {p.name: (None if p.type_ is Parameter.Type.NOT_SET else p.value) for p in params}
        try:
            config = build_config(self.parameter_values(overrides))
        except (ConfigError, KeyError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if self.config is not None and any(p.name in LIVE_PARAMETERS for p in params):
            with self._lock:
                self.config = _replace_live(self.config, config)
                if self.safety is not None:
                    self.safety.limits = config.limits
                    self.safety.watchdog.timeout_s = config.limits.command_timeout_s
        return SetParametersResult(successful=True)

    # -- lifecycle ------------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the configuration, open the backend, start publishing state."""
        try:
            config = build_config(self.parameter_values())
        except ConfigError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            self.configure_error = str(exc)
            return TransitionCallbackReturn.FAILURE
        driver = SimDriver(config.rig, config.camera, seed=config.seed)
        try:
            driver.open()
        except DriverError as exc:
            self.get_logger().error(f'configure failed: backend {config.backend}: {exc}')
            self.configure_error = str(exc)
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ''
        self.config, self.driver = config, driver
        self.safety = SafetyLayer(config.limits)
        self.counters = _Counters()
        self.acks.reset(image=config.lockstep, joint_states=config.lockstep and config.lockstep_joint_states)
        self._base_stalled = False
        self._sim_error = None
        self._t = 0.0
        self._clock_t = -math.inf
        self._wall_epoch_ns = 0 if config.sim_time else self.get_clock().now().nanoseconds
        self._create_entities(config)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run_guarded, name='pantilt_sim', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"configured: backend {config.backend}, {'sim time' if config.sim_time else 'wall clock'}"
            + (', lock-step' if config.lockstep else ''))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the motors (zero torque until a fresh command)."""
        with self._lock:
            self.safety.reset()
            try:
                self.driver.enable()
            except DriverError as exc:
                self.get_logger().error(f'activate failed: {exc}')
                return TransitionCallbackReturn.FAILURE
            self.active = True
        self.get_logger().info('active: motors enabled')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero torque and disable the motors; state keeps being published."""
        self._power_off()
        self.get_logger().info('inactive: motors disabled')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the simulation and close the backend."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Power off and close whatever is open."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Power off and close; the node can be configured again."""
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def _power_off(self) -> None:
        with self._lock:
            self.active = False
            if self.driver is not None:
                self.driver.disable()
            if self.safety is not None:
                self.safety.reset()

    def _teardown(self) -> None:
        self._power_off()
        self._stop.set()
        self.acks.stop()
        with self._base_cond:
            self._base_cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for entity in self._entities:
            if hasattr(entity, 'cancel'):
                entity.cancel()
                self.destroy_timer(entity)
            elif hasattr(entity, 'publish'):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        if self.driver is not None:
            with self._lock:
                self.driver.close()
        self.driver = None
        self.config = None

    def destroy_node(self) -> None:
        """Stop the simulation thread before the node goes."""
        self._teardown()
        super().destroy_node()

    # -- ROS entities ---------------------------------------------------------------------------------
    def _create_entities(self, config: HardwareConfig) -> None:
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_joint_states = self.create_publisher(JointState, '/pantilt/joint_states', reliable)
        self.pub_ground_truth = self.create_publisher(
            JointState, '/sim/ground_truth', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_image = self.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
        self.pub_camera_info = self.create_publisher(CameraInfo, '/camera/camera_info',
                                                     qos_profile_sensor_data)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', reliable)
        self._entities = [self.pub_joint_states, self.pub_ground_truth, self.pub_image, self.pub_camera_info,
                          self.pub_diagnostics]
        if config.sim_time:
            self.pub_clock = self.create_publisher(ClockMsg, '/clock', reliable)
            self._entities.append(self.pub_clock)
        # The command subscription is created before the ack's: a single-threaded executor takes ready
        # subscriptions in creation order, so a command published before its ack is applied first.
        self._entities += [
            self.create_subscription(Float64MultiArray, '/pantilt/effort_command', self._on_command,
                                     reliable),
            self.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion', self._on_base_motion,
                                     reliable, raw=True),
            # deep: a burst of acks (each joint-state sample's) must not push an image's out of the queue
            self.create_subscription(Header, '/control/processed', self._on_processed,
                                     QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)),
            self.create_timer(config.diagnostics_period_s, self._publish_diagnostics,
                              clock=Clock(clock_type=ClockType.STEADY_TIME)),
        ]
        self._camera_info = self._make_camera_info(config)

    def _make_camera_info(self, config: HardwareConfig) -> CameraInfo:
        cam = config.camera
        f = float(cam.focal_px)
        cx, cy = cam.centre
        info = CameraInfo(width=cam.width, height=cam.height, distortion_model='plumb_bob')
        info.header.frame_id = config.frame_id
        info.d = [0.0] * 5
        info.k = [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    # -- callbacks (executor thread) ------------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        with self._lock:
            if self.safety is None:
                return
            if not self.active:
                self.safety.counters.dropped.setdefault('inactive', 0)
                self.safety.counters.dropped['inactive'] += 1
                return
            check, event = self.safety.submit(msg.data, self._t)
        if not check.accepted:
            self.get_logger().warning(f'command dropped: {check.reason}', throttle_duration_sec=1.0)
        if event is WatchdogEvent.RECOVERED:
            self.get_logger().info('watchdog: fresh commands, torque restored')

    def _on_base_motion(self, data: bytes) -> None:
        """One serialised trajectory (raw: building 51 points of rclpy messages held the GIL for ms)."""
        if self.driver is None:
            return
        try:
            (sec, nanosec), _, _, points = cdr.read_multi_dof_joint_trajectory(data)
            t0 = (sec * 10**9 + nanosec) * 1e-9 - self._epoch_s()
            samples = []
            for point in points:
                if not point.transforms:
                    raise ValueError('point without a transform')
                qx, qy, qz, qw = point.transforms[0][3:7]
                yaw, pitch = yaw_pitch_from_quaternion(qx, qy, qz, qw)
                rate = (point.velocities[0][5], point.velocities[0][4]) if point.velocities else (0.0, 0.0)
                accel = (point.accelerations[0][5], point.accelerations[0][4]) if point.accelerations \
                    else (0.0, 0.0)
                t = t0 + point.time_from_start[0] + point.time_from_start[1] * 1e-9
                samples.append((t, (yaw, pitch), rate, accel))
            if not samples:
                raise ValueError('no points')
            with self._lock:
                for sample in samples:
                    self.driver.base_motion.add(*sample)
        except (ValueError, IndexError, cdr.CdrError) as exc:
            self.counters.base_motion_dropped += 1
            self.get_logger().warning(f'base motion dropped: {exc}', throttle_duration_sec=1.0)
            return
        self.counters.base_motion_msgs += 1
        with self._base_cond:
            self._base_stalled = False
            self._base_cond.notify_all()

    def _on_processed(self, msg: Header) -> None:
        if msg.frame_id not in ('image', 'joint_states', ''):
            self.counters.acks_dropped += 1
            return
        self.counters.acks += 1
        if not self.acks.add(msg.frame_id, _stamp_ns(msg.stamp)):
            self.counters.acks_stale += 1

    # -- simulation thread ----------------------------------------------------------------------------
    def _epoch_s(self) -> float:
        return self._wall_epoch_ns * 1e-9

    def _run_guarded(self) -> None:
        try:
            self._run()
        except Exception as exc:  # reported on /diagnostics, the motors are switched off
            if self._stop.is_set() or not self.context.ok():
                return                # shutting down (SIGINT/SIGTERM): the context went first
            self._sim_error = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'simulation stopped: {self._sim_error}')
            self._power_off()

    def _wait_ack(self, kind: str, stamp_ns: int) -> None:
        if not self.acks.wait(kind, stamp_ns, self.config.lockstep_timeout_s):
            self.counters.lockstep_misses[kind] += 1

    def _wait_base(self, t: float) -> None:
        """Lock-step: wait until the base motion covers ``t`` (unless it stalled: no message since a miss).

        At ``t = 0`` the wait is at most ``BASE_WAIT_AT_ZERO_S`` and never a miss: a sim-time publisher
        cannot publish at sim time 0 (its clock reads 0, "not started"; the disturbance node starts its
        motion at its first tick), so without a message then the base is static at zero, as that motion
        is. Before blocking at ``t > 0`` the node publishes ``/clock`` at ``t`` (when its last one is
        older), so that such a publisher's timers see the instant the simulation waits at.
        """
        driver = self.driver
        cfg = self.config
        if self._base_stalled or not cfg.lockstep_base_motion:
            return

        def covered() -> bool:
            return (driver.base_motion.last_time or -math.inf) >= t - 1e-9 or self._stop.is_set()

        with self._base_cond:
            if covered():
                return
        if t <= 0.0:
            with self._base_cond:
                self._base_cond.wait_for(covered, min(cfg.lockstep_timeout_s, BASE_WAIT_AT_ZERO_S))
            return
        if cfg.sim_time and t > self._clock_t:
            self._publish_clock(t)
        with self._base_cond:
            ok = self._base_cond.wait_for(covered, cfg.lockstep_timeout_s)
            if not ok:
                self._base_stalled = True
                self.counters.base_motion_misses += 1

    def _publish_clock(self, t: float) -> None:
        stamp = _stamp(t)
        self.pub_clock.publish(cdr.clock(stamp.sec, stamp.nanosec))
        self.counters.clock += 1
        self._clock_t = t

    def _run(self) -> None:
        cfg = self.config
        driver = self.driver
        timing = cfg.timing
        rng = np.random.default_rng(np.random.SeedSequence(cfg.seed).spawn(3)[2])
        epoch = self._epoch_s()
        js_period = 1.0 / cfg.joint_state_rate_hz
        k_js = k_clock = k_frame = 0
        pending: list[tuple[float, int, float, bytes]] = []   # (delivery, seq, exposure, data)
        buffer = np.empty((cfg.camera.height, cfg.camera.width), dtype=np.uint8)
        height, width = cfg.camera.height, cfg.camera.width
        written = np.zeros(2)
        t = 0.0
        wall0 = time.monotonic()
        sim0 = 0.0
        eps = 1e-12
        while not self._stop.is_set():
            lockstep = cfg.lockstep and cfg.sim_time
            if cfg.sim_time and t >= k_clock * cfg.clock_period_s - eps:
                self._publish_clock(t)
                k_clock = math.floor(t / cfg.clock_period_s + 1e-9) + 1
            if t >= timing.exposure_time(k_frame) - eps:
                if lockstep:
                    self._wait_base(t)
                with self._lock:
                    driver.capture(buffer, timing.target_visible(t), timing.target_offset_at(t))
                heapq.heappush(pending, (t + timing.delivery_delay(rng), k_frame, t, buffer.tobytes()))
                k_frame += 1
            while pending and pending[0][0] <= t + eps:
                _, _, exposure, data = heapq.heappop(pending)
                stamp = _stamp(epoch + exposure)
                self._camera_info.header.stamp = stamp
                # as bytes: rclpy would copy the pixels into a message and again into CDR (docs/latency.md)
                image = cdr.image(stamp.sec, stamp.nanosec, cfg.frame_id, height, width, 'mono8', False,
                                  width, data)
                if self._trace is not None:
                    self._trace.mark('image_publish', _stamp_ns(stamp))
                self.pub_image.publish(image)
                if self._trace is not None:
                    self._trace.mark('image_published', _stamp_ns(stamp))
                self.pub_camera_info.publish(self._camera_info)
                self.counters.images += 1
                if lockstep:
                    self._wait_ack('image', _stamp_ns(stamp))
                    # the oldest image still to come: the earliest pending exposure, or the next one
                    oldest = min([p[2] for p in pending] + [timing.exposure_time(k_frame)])
                    self.acks.set_floor('image', _stamp_ns(_stamp(epoch + oldest)))
            if t >= k_js * js_period - eps:
                if lockstep:
                    self._wait_base(t)
                with self._lock:
                    sample = driver.read_state()
                    gt = driver.ground_truth()
                    self._base_coverage = driver.base_angle()[2]
                stamp = _stamp(epoch + sample.stamp_s)
                self.pub_joint_states.publish(cdr.joint_state(
                    stamp.sec, stamp.nanosec, '', JOINT_NAMES, sample.position.tolist(),
                    sample.velocity.tolist(), sample.effort.tolist()))
                self.pub_ground_truth.publish(cdr.joint_state(
                    stamp.sec, stamp.nanosec, '', GROUND_TRUTH_NAMES, gt.positions(), gt.velocities(), ()))
                self.counters.joint_states += 1
                k_js += 1
                if lockstep and cfg.lockstep_joint_states:
                    stamp_ns = _stamp_ns(stamp)
                    self._wait_ack('joint_states', stamp_ns)
                    self.acks.set_floor('joint_states', stamp_ns + 1)
            if self._stop.is_set():
                break
            # Torque for the coming step: the safety layer's verdict at this instant.
            with self._lock:
                cfg = self.config if self.config is not None else cfg
                torque, event = self.safety.output(t, driver.plant.joint_angle)
                if self.active and not np.array_equal(torque, written):
                    driver.write_torque(torque)
                    written = torque
                elif not self.active:
                    written = np.zeros(2)
            if event is WatchdogEvent.TRIPPED:
                self.get_logger().warning(
                    f'watchdog: no command for {cfg.limits.command_timeout_s} s, torque set to zero')
            t_next = min(k_js * js_period, timing.exposure_time(k_frame), t + cfg.integration_step_s)
            if cfg.sim_time:
                t_next = min(t_next, k_clock * cfg.clock_period_s)
            if pending:
                t_next = min(t_next, pending[0][0])
            rate = cfg.real_time_factor if cfg.sim_time else 1.0
            if rate > 0.0:
                lag = wall0 + (t_next - sim0) / rate - time.monotonic()
                if lag > 0.0:
                    self._stop.wait(lag)
                elif lag < -0.1:            # far behind (lock-step waits, load): re-anchor, do not burst
                    wall0, sim0 = time.monotonic(), t_next
                    self.counters.pacing_overruns += 1
            with self._lock:
                driver.advance(t_next - t)
                t = t_next
                self._t = t

    # -- diagnostics ----------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        cfg = self.config
        if cfg is None:
            return
        now = time.monotonic()
        with self._lock:
            t = self._t
            safety = self.safety
            fault = self.driver.fault if self.driver is not None else None
            tripped = safety.watchdog.tripped
            values: dict[str, Any] = {
                'active': self.active, 'sim_time_s': round(t, 6), 'watchdog_tripped': tripped,
                'watchdog_trips': safety.watchdog.trips, 'commands_accepted': safety.counters.accepted,
                'commands_dropped': safety.counters.dropped_total, 'torque_clipped': safety.counters.clipped,
                'travel_limited': safety.counters.travel_limited}
            for reason, n in safety.counters.dropped.items():
                values[f'commands_dropped_{reason}'] = n
        if self._diag_mark is not None:
            wall_dt = now - self._diag_mark[0]
            self._rtf = (t - self._diag_mark[1]) / wall_dt if wall_dt > 0 else math.nan
        self._diag_mark = (now, t)
        c = self.counters
        values.update({
            'real_time_factor': round(self._rtf, 3), 'joint_states_published': c.joint_states,
            'images_published': c.images, 'clock_published': c.clock,
            'joint_state_rate_hz_sim': cfg.joint_state_rate_hz, 'frame_rate_hz_sim': cfg.timing.frame_rate_hz,
            'base_motion': self._base_coverage.name.lower(), 'base_motion_msgs': c.base_motion_msgs,
            'base_motion_dropped': c.base_motion_dropped, 'base_motion_misses': c.base_motion_misses,
            'lockstep_acks': c.acks, 'lockstep_acks_stale': c.acks_stale,
            'lockstep_acks_kept': len(self.acks),
            'lockstep_misses_image': c.lockstep_misses['image'],
            'lockstep_misses_joint_states': c.lockstep_misses['joint_states'],
            'pacing_overruns': c.pacing_overruns})
        status = DiagnosticStatus(name=f'{self.get_name()}: {cfg.backend}',
                                  hardware_id=f'pantilt_{cfg.backend}')
        if fault or self._sim_error:
            status.level, status.message = DiagnosticStatus.ERROR, fault or self._sim_error
        elif tripped:
            status.level, status.message = DiagnosticStatus.WARN, 'watchdog tripped: torque zero'
        elif self._base_coverage in (BaseCoverage.NONE, BaseCoverage.BEFORE):
            status.level, status.message = DiagnosticStatus.WARN, 'no base motion received: static base'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'active' if self.active else 'inactive'
        status.values = [KeyValue(key=k, value=str(val)) for k, val in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = _stamp(self._epoch_s() + t)
        self.pub_diagnostics.publish(array)


def _replace_live(old: HardwareConfig, new: HardwareConfig) -> HardwareConfig:
    """``old`` with the live-applicable values of ``new``."""
    return replace(old, lockstep_timeout_s=new.lockstep_timeout_s, real_time_factor=new.real_time_factor,
                   diagnostics_period_s=new.diagnostics_period_s, limits=new.limits)


def start(node: HardwareNode) -> str:
    """Configure and activate ``node`` through its own transitions; the failure reason or ''."""
    node.trigger_configure()
    if node.config is None:
        return getattr(node, 'configure_error', '') or 'configure failed'
    node.trigger_activate()
    if not node.active:
        return 'activate failed'
    return ''


def main(args: list[str] | None = None, _ready: Callable[[HardwareNode], None] | None = None) -> int:
    """Run the hardware node (``ros2 run pantilt_hw hardware``).

    SIGINT and SIGTERM are handled here rather than by rclpy: rclpy's handler shuts the context down at
    once, under the simulation thread's feet (``Failed to publish: publisher's context is invalid``).
    Here a signal only raises a flag; the spin loop sees it within ``SPIN_PERIOD_S``, then the simulation
    thread is stopped and joined, the entities destroyed, and only then the context shut down: a clean
    stop, exit 0, whenever the signal lands (also during start-up).
    """
    stop = threading.Event()
    handlers = {sig: signal.signal(sig, lambda signum, frame: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    code = 0
    try:
        keep_large_buffers()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        executor = make_executor()
        node = HardwareNode()
        refused = configure_sched_fifo(process_thread_priority([node]))
        if refused:
            node.get_logger().warning(refused)
        if not stop.is_set() and node.get_parameter('autostart').value:
            reason = start(node)
            if reason:
                node.get_logger().fatal(f'cannot start: {reason}')
                return 1
        executor.add_node(node)
        if _ready is not None:
            _ready(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
        print(f'hardware: invalid parameter: {exc}', file=sys.stderr)
        code = 1
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    return code


if __name__ == '__main__':
    sys.exit(main())
