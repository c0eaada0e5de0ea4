"""The ``disturbance`` node: the Stewart platform that shakes the pan/tilt base (the paper's Section 4).

Publishes the base motion (pose, rate, acceleration, with a look-ahead of future points) on
``/stewart/base_motion`` and the six leg lengths on ``/stewart/leg_lengths`` at ``rate_hz``, stamped with
the node's clock (``use_sim_time`` supported: stamps then sit on the ``lookahead_step_s`` grid).
Services ``~/start`` and ``~/stop`` (std_srvs/Trigger); status on ``/diagnostics`` at about 1 Hz.
The waveform maths is in :mod:`stewart_disturbance.waveforms`, the platform in
:mod:`stewart_disturbance.kinematics`; see docs/stewart.md.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pantilt_runtime.main import run_node
from pantilt_runtime.parameters import ParameterRefusals, ParameterSpec, declare_parameters
from pantilt_runtime.realtime import declare_thread_priority
from rcl_interfaces.msg import (
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from pantilt_runtime import cdr
from stewart_disturbance.kinematics import (
    LEG_NAMES,
    MotionCheck,
    StewartGeometry,
    StewartPlatform,
    WorkspaceError,
    check_motion,
)
from stewart_disturbance.waveforms import AXES, ROTATION_AXES, BaseMotion, WaveformError

WAVEFORMS = ('tones', 'chirp', 'sea', 'replay')
MAX_LOOKAHEAD_POINTS = 500
NS = 1_000_000_000
BASE_JOINTS = ('base',)    # /stewart/base_motion's joint_names


class ConfigError(ValueError):
    """A parameter set that cannot run (invalid value, or a motion outside the workspace)."""


class State(StrEnum):
    """What the platform is doing."""

    IDLE = 'idle'              # at home
    RUNNING = 'running'        # moving
    STOPPING = 'stopping'      # ramping out to home
    FAULTED = 'faulted'        # holding the last valid pose after a workspace fault
    RELEASING = 'releasing'    # ramping from the held pose to home after ~/stop


def _parameter_specs() -> list[ParameterSpec]:
    """Every parameter of the node; a Parameter.Type default means "empty array"."""
    S = ParameterSpec
    g = StewartGeometry()
    names = 'names among ' + ' '.join(AXES)
    table = [
        S('rate_hz', 100.0, 'publication rate of base_motion and leg_lengths, Hz', (1.0, 1000.0)),
        S('lookahead_s', 0.25, 'span of future points in each base_motion message, s', (0.0, 5.0)),
        S('lookahead_step_s', 0.01, 'spacing of the look-ahead points (and of the sim-time stamp grid), s',
          (0.001, 1.0)),
        S('autostart', True, 'start the motion at the first tick (else wait for ~/start)'),
        S('frame_id', 'stewart_home', 'header.frame_id of base_motion: the home pose of the top platform',
          read_only=True),
        S('waveform', 'tones', 'waveform kind', constraints='one of: ' + ', '.join(WAVEFORMS)),
        S('ramp_in_s', 2.0, 'smooth (quintic) ramp-in duration, s', (0.0, 600.0)),
        S('ramp_out_s', 2.0, 'smooth ramp-out duration (also used by ~/stop), s', (0.0, 600.0)),
        S('start_s', 0.0, 'delay of the motion after start, s', (0.0, 1.0e6)),
        S('stop_s', 0.0, 'motion time at which the motion has ramped out (0: run until ~/stop), s',
          (0.0, 1.0e6)),
        S('check_horizon_s', 120.0, 'motion time over which a new motion is checked against the workspace '
          'before it is accepted, s', (1.0, 3600.0)),
        S('tones.axes', list(AXES), 'waveform tones: axes whose <axis>.* tone parameters are used; the '
          'others do not move (an empty list in a params file does not clear an array, this does)',
          constraints=names),
    ]
    for axis in AXES:
        unit = 'deg' if axis in ROTATION_AXES else 'm'
        table += [
            S(f'{axis}.amplitudes_{unit}', Parameter.Type.DOUBLE_ARRAY,
              f'waveform tones: amplitude of each {axis} tone, {unit}'),
            S(f'{axis}.frequencies_hz', Parameter.Type.DOUBLE_ARRAY,
              f'waveform tones: frequency of each {axis} tone, Hz',
              constraints='same length as the amplitudes'),
            S(f'{axis}.phases_deg', Parameter.Type.DOUBLE_ARRAY,
              f'waveform tones: phase of each {axis} tone, deg', constraints='empty (all 0) or same length'),
        ]
    table += [
        S('chirp.axes', ['yaw'], 'waveform chirp: axes that move', constraints=names),
        S('chirp.amplitude_deg', 2.0, 'chirp amplitude on rotation axes, deg', (0.0, 90.0)),
        S('chirp.amplitude_m', 0.01, 'chirp amplitude on translation axes, m', (0.0, 1.0)),
        S('chirp.f0_hz', 0.1, 'chirp start frequency, Hz', (0.0, 100.0)),
        S('chirp.f1_hz', 1.0, 'chirp stop frequency, Hz', (0.0, 100.0)),
        S('chirp.duration_s', 60.0, 'sweep duration (then a steady tone at f1), s', (0.001, 1.0e6)),
        S('chirp.method', 'linear', 'frequency law', constraints='linear or log'),
        S('sea.axes', ['pitch', 'yaw'], 'waveform sea: axes that move (independent seeds)',
          constraints=names),
        S('sea.rms_deg', 1.0, 'RMS angle on rotation axes, deg', (0.0, 45.0)),
        S('sea.rms_m', 0.005, 'RMS displacement on translation axes, m', (0.0, 1.0)),
        S('sea.peak_frequency_hz', 0.3, 'spectral peak frequency f_p, Hz', (0.001, 100.0)),
        S('sea.gamma', 1.0, 'JONSWAP peak enhancement (1: Pierson-Moskowitz)', (1.0, 20.0)),
        S('sea.n_tones', 64, 'number of tones realising the spectrum', (1, 10000)),
        S('sea.f_min_hz', 0.0, 'low band edge, Hz (0: 0.5 f_p)', (0.0, 100.0)),
        S('sea.f_max_hz', 0.0, 'high band edge, Hz (0: 3 f_p)', (0.0, 100.0)),
        S('sea.seed', 0, 'seed of the random frequencies and phases', (0, 2**31 - 1)),
        S('replay.file', '', 'waveform replay: CSV file with a header (relative: to the working directory)'),
        S('replay.axes', ['pitch', 'yaw'], 'axes replayed: CSV columns of the same names', constraints=names),
        S('replay.time_column', 't', 'name of the time column (s)'),
        S('replay.angle_unit', 'deg', 'unit of the rotation columns', constraints='deg or rad'),
        S('stewart.base_radius_m', g.base_radius, 'base joint circle radius, m', (0.01, 10.0), True),
        S('stewart.top_radius_m', g.top_radius, 'top joint circle radius, m', (0.01, 10.0), True),
        S('stewart.base_half_angle_deg', math.degrees(g.base_half_angle),
          'half the angular spacing of a base joint pair, deg', (0.1, 59.9), True),
        S('stewart.top_half_angle_deg', math.degrees(g.top_half_angle),
          'half the angular spacing of a top joint pair, deg', (0.1, 59.9), True),
        S('stewart.home_height_m', g.home_height, 'top above base joint plane at home, m', (0.01, 10.0),
          True),
        S('stewart.leg_min_m', g.leg_min, 'shortest leg length, m', (0.01, 10.0), True),
        S('stewart.leg_max_m', g.leg_max, 'longest leg length, m', (0.01, 10.0), True),
        S('stewart.leg_speed_max_mps', g.leg_speed_max, 'leg speed limit, m/s', (0.001, 10.0), True),
    ]
    return table


def _parameter_table() -> list[tuple[str, Any, ParameterDescriptor]]:
    """(name, default, descriptor) of every parameter; a Parameter.Type default means "empty array"."""
    return [(spec.name, spec.default, spec.descriptor()) for spec in _parameter_specs()]


def geometry_from(p: dict[str, Any]) -> StewartGeometry:
    """Build the platform geometry from the node's ``stewart.*`` parameters."""
    return StewartGeometry(
        base_radius=p['stewart.base_radius_m'], top_radius=p['stewart.top_radius_m'],
        base_half_angle=math.radians(p['stewart.base_half_angle_deg']),
        top_half_angle=math.radians(p['stewart.top_half_angle_deg']),
        home_height=p['stewart.home_height_m'], leg_min=p['stewart.leg_min_m'],
        leg_max=p['stewart.leg_max_m'], leg_speed_max=p['stewart.leg_speed_max_mps'])


def _axes(p: dict[str, Any], key: str) -> list[str]:
    axes = list(p[key])
    for a in axes:
        if a not in AXES:
            raise ConfigError(f'{key}: unknown axis {a!r} (axes: {", ".join(AXES)})')
    if len(set(axes)) != len(axes):
        raise ConfigError(f'{key}: an axis is listed twice: {axes}')
    return axes


def motion_config(p: dict[str, Any]) -> dict[str, Any]:
    """Translate the node's parameters into a :meth:`BaseMotion.from_config` mapping.

    Raises:
        ConfigError: a cross-parameter inconsistency (array lengths, unknown waveform or axis).
    """
    cfg: dict[str, Any] = {'ramp_in_s': p['ramp_in_s'], 'ramp_out_s': p['ramp_out_s'],
                           'start_s': p['start_s']}
    if p['stop_s'] > 0.0:
        cfg['stop_s'] = p['stop_s']
    kind = p['waveform']
    if kind not in WAVEFORMS:
        raise ConfigError(f'waveform: {kind!r} is not one of {", ".join(WAVEFORMS)}')
    if kind == 'tones':
        for axis in _axes(p, 'tones.axes'):
            unit = 'deg' if axis in ROTATION_AXES else 'm'
            amps, freqs, phases = (p[f'{axis}.amplitudes_{unit}'], p[f'{axis}.frequencies_hz'],
                                   p[f'{axis}.phases_deg'])
            if len(amps) != len(freqs):
                raise ConfigError(f'{axis}: {len(amps)} amplitudes_{unit} but {len(freqs)} frequencies_hz')
            if phases and len(phases) != len(amps):
                raise ConfigError(f'{axis}: {len(phases)} phases_deg for {len(amps)} tones '
                                  '(give none or one each)')
            if amps:
                phases = phases or [0.0] * len(amps)
                cfg[axis] = [{f'amplitude_{unit}': a, 'frequency_hz': f, 'phase_deg': ph}
                             for a, f, ph in zip(amps, freqs, phases)]
    elif kind == 'chirp':
        for axis in _axes(p, 'chirp.axes'):
            amp = ({'amplitude_deg': p['chirp.amplitude_deg']} if axis in ROTATION_AXES
                   else {'amplitude_m': p['chirp.amplitude_m']})
            cfg[axis] = [{'kind': 'chirp', **amp, 'f0_hz': p['chirp.f0_hz'], 'f1_hz': p['chirp.f1_hz'],
                          'duration_s': p['chirp.duration_s'], 'method': p['chirp.method']}]
    elif kind == 'sea':
        for axis in _axes(p, 'sea.axes'):
            rms = ({'rms_deg': p['sea.rms_deg']} if axis in ROTATION_AXES else {'rms_m': p['sea.rms_m']})
            spec = {'kind': 'sea', **rms, 'peak_frequency_hz': p['sea.peak_frequency_hz'],
                    'gamma': p['sea.gamma'], 'n_tones': p['sea.n_tones'], 'seed': p['sea.seed']}
            if p['sea.f_min_hz'] > 0.0:
                spec['f_min_hz'] = p['sea.f_min_hz']
            if p['sea.f_max_hz'] > 0.0:
                spec['f_max_hz'] = p['sea.f_max_hz']
            cfg[axis] = [spec]
    else:
        if not p['replay.file']:
            raise ConfigError('replay.file: empty (waveform replay needs a CSV file)')
        unit = p['replay.angle_unit']
        if unit not in ('deg', 'rad'):
            raise ConfigError(f"replay.angle_unit: must be 'deg' or 'rad', got {unit!r}")
        for axis in _axes(p, 'replay.axes'):
            cfg[axis] = [{'kind': 'replay', 'file': p['replay.file'], 'time_column': p['replay.time_column'],
                          'unit': unit if axis in ROTATION_AXES else 'm'}]
    return cfg


def quaternion_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w) of R = Rz(yaw)·Ry(pitch)·Rx(roll), angles in rad; shape (4, ...)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy])


def _inside(platform: StewartPlatform, pose: np.ndarray, pose_rate: np.ndarray) -> bool:
    """True when ``pose`` (6,) moving at ``pose_rate`` is inside the platform's limits."""
    try:
        platform.check_pose(pose, pose_rate)
    except WorkspaceError:
        return False
    return True


class DisturbanceNode(ParameterRefusals, Node):
    """Base-motion generator node (see the module docstring).

    Args:
        **kwargs: passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``).

    Raises:
        ConfigError: the parameters at start are invalid or their motion leaves the workspace.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('disturbance', **kwargs)
        declare_thread_priority(self)
        self._names: list[str] = []
        try:
            self._names += declare_parameters(self, _parameter_specs())
        except ParameterException as exc:
            raise ConfigError(f'invalid parameter: {exc}') from None
        params = self._current_parameters()
        try:
            self._platform = StewartPlatform(geometry_from(params))
        except ValueError as exc:
            raise ConfigError(f'stewart geometry: {exc}') from None
        self._params = params
        self._motion, self._check = self._build_motion(params)
        self._pending: tuple[dict[str, Any], BaseMotion | None, MotionCheck | None] | None = None

        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._pub_motion = self.create_publisher(MultiDOFJointTrajectory, '/stewart/base_motion', qos)
        self._pub_legs = self.create_publisher(JointState, '/stewart/leg_lengths', qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos)
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)

        self._state = State.IDLE
        self._start_pending = bool(params['autostart'])
        self._t0_ns: int | None = None
        self._active: BaseMotion = self._motion
        self._held = np.zeros(6)
        self._release_t0_ns = 0
        self._last_stamp_ns = -1
        self._last_value = np.zeros(6)
        self._faults = 0
        self._last_fault = ''
        self._published = 0
        self._skipped = 0
        self._run_peak_use = 0.0
        self._diag_count = 0
        self._diag_clock_ns: int | None = None
        self._motion_time = 0.0
        self._build_messages()

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._timer = self.create_timer(1.0 / params['rate_hz'], self._on_tick)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f'{params["waveform"]} motion, peak leg use {100 * self._check.peak_leg_use:.1f} % of stroke '
            f'and {self._check.peak_leg_speed:.4f} m/s over {self._check.horizon:.0f} s; '
            f'{params["rate_hz"]:g} Hz, '
            f'{"autostart" if params["autostart"] else "waiting for ~/start"}')

    # ----------------------------------------------------------------------------------------------------
    # Parameters

    def _current_parameters(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name in self._names:
            try:
                v = self.get_parameter(name).value
            except ParameterUninitializedException:
                v = []
            out[name] = list(v) if isinstance(v, Sequence) and not isinstance(v, str) else v
        return out

    def _sim_time(self) -> bool:
        return bool(self.get_parameter('use_sim_time').value)

    def _validate(self, p: dict[str, Any], sim_time: bool) -> None:
        step = p['lookahead_step_s']
        if p['lookahead_s'] / step > MAX_LOOKAHEAD_POINTS + 1e-9:
            raise ConfigError(f'lookahead_s / lookahead_step_s = {p["lookahead_s"] / step:.0f} points, '
                              f'more than {MAX_LOOKAHEAD_POINTS}')
        if sim_time and p['rate_hz'] * step > 1.0 + 1e-9:
            raise ConfigError(f'with use_sim_time the stamps sit on the {step:g} s grid: rate_hz '
                              f'({p["rate_hz"]:g}) must not exceed 1/lookahead_step_s ({1.0 / step:g} Hz)')
        if 0.0 < p['stop_s'] < p['start_s']:
            raise ConfigError(f'stop_s ({p["stop_s"]:g}) is before start_s ({p["start_s"]:g})')

    def _build_motion(self, p: dict[str, Any],
                      sim_time: bool | None = None) -> tuple[BaseMotion, MotionCheck]:
        """Validate the parameter set ``p`` and build its motion; ConfigError with the reason otherwise."""
        self._validate(p, self._sim_time() if sim_time is None else sim_time)
        try:
            motion = BaseMotion.from_config(motion_config(p), base_dir=Path.cwd())
        except WaveformError as exc:
            raise ConfigError(f'waveform: {exc}') from None
        try:
            check = check_motion(motion, self._platform, p['check_horizon_s'])
        except WorkspaceError as exc:
            raise ConfigError(f'motion outside the workspace: {exc}') from None
        return motion, check

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        candidate = dict(self._params)
        sim_time = self._sim_time()
        rebuild = False
        for prm in parameters:
            if prm.name == 'use_sim_time':
                sim_time = bool(prm.value)
                continue
            if prm.name not in candidate:
                continue
            v = prm.value
            candidate[prm.name] = list(v) if isinstance(v, Sequence) and not isinstance(v, str) else v
            rebuild = True
        try:
            self._validate(candidate, sim_time)
            motion, check = self._build_motion(candidate, sim_time) if rebuild else (None, None)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending = (candidate, motion, check)
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters: list[Parameter]) -> None:
        if self._pending is None:
            return
        candidate, motion, check = self._pending
        self._pending = None
        old_rate = self._params['rate_hz']
        self._params = candidate
        if motion is not None:
            self._motion, self._check = motion, check
            if self._state is State.IDLE:
                self._active = motion
            else:
                self.get_logger().info('new waveform accepted: it takes effect at the next ~/start')
        if candidate['rate_hz'] != old_rate:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / candidate['rate_hz'], self._on_tick)
        self._build_messages()

    # ----------------------------------------------------------------------------------------------------
    # Services

    def _now_on_grid_ns(self) -> int:
        now = self.get_clock().now().nanoseconds
        if self._sim_time():
            step = self._step_ns()
            return (now // step) * step
        return now

    def _step_ns(self) -> int:
        return max(1, round(self._params['lookahead_step_s'] * NS))

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._start_pending:
            response.success, response.message = False, 'already starting'
        elif self._state in (State.RUNNING, State.STOPPING):
            response.success, response.message = False, f'already {self._state.value}'
        elif self._state in (State.FAULTED, State.RELEASING):
            response.success = False
            response.message = f'faulted ({self._last_fault}): call ~/stop to return home first'
        else:
            self._active = self._motion
            self._start_pending = True
            response.success, response.message = True, 'started'
            self.get_logger().info('start')
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        ramp = self._params['ramp_out_s']
        response.success = True
        if self._start_pending:
            self._start_pending = False
            response.message = 'start cancelled'
        elif self._state is State.RUNNING:
            t_req = (self._now_on_grid_ns() - self._t0_ns) / NS
            self._active = self._active.stopped_at(t_req)
            self._state = State.STOPPING
            response.message = f'stopping: ramping out over {self._active.stop - max(t_req, 0.0):.3f} s'
        elif self._state is State.FAULTED:
            self._release_t0_ns = self._now_on_grid_ns()
            self._state = State.RELEASING
            response.message = f'releasing the held pose to home over {ramp:g} s'
        else:
            response.message = f'already {self._state.value}'
        self.get_logger().info(f'stop: {response.message}')
        return response

    # ----------------------------------------------------------------------------------------------------
    # Publication

    def _build_messages(self) -> None:
        """Fix the look-ahead's point count and each point's ``time_from_start`` (s, ns)."""
        step = self._params['lookahead_step_s']
        n = math.floor(self._params['lookahead_s'] / step + 1e-9) + 1
        self._n_points = n
        step_ns = self._step_ns()
        self._offsets = [divmod(k * step_ns, NS) for k in range(n)]

    def _target(self, times_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose, rate and acceleration (6, n) at clock times ``times_ns`` for the current state."""
        n = times_ns.size
        if self._state in (State.RUNNING, State.STOPPING):
            s = self._active.sample((times_ns - self._t0_ns) / NS)
            return s.value, s.rate, s.accel
        if self._state is State.FAULTED:
            return np.repeat(self._held[:, None], n, axis=1), np.zeros((6, n)), np.zeros((6, n))
        if self._state is State.RELEASING:
            T = max(self._params['ramp_out_s'], 1e-9)
            u = np.clip((times_ns - self._release_t0_ns) / NS / T, 0.0, 1.0)
            u2 = u * u
            S = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
            dS = 30.0 * u2 * (1.0 - u) ** 2 / T
            ddS = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
            h = self._held[:, None]
            return h * (1.0 - S), -h * dS, -h * ddS
        return np.zeros((6, n)), np.zeros((6, n)), np.zeros((6, n))

    def _on_tick(self) -> None:
        clock_ns = self.get_clock().now().nanoseconds
        if clock_ns == 0:
            return                                   # sim time before the first /clock
        sim = self._sim_time()
        step_ns = self._step_ns()
        stamp_ns = (clock_ns // step_ns) * step_ns if sim else clock_ns
        if stamp_ns <= self._last_stamp_ns:
            if stamp_ns == self._last_stamp_ns:
                return                               # same grid instant: already published
            self.get_logger().warn(f'clock went back by {(self._last_stamp_ns - stamp_ns) / NS:.3f} s')
        elif sim and self._last_stamp_ns >= 0:
            self._skipped += max(0, (stamp_ns - self._last_stamp_ns) // step_ns - 1)
        self._last_stamp_ns = stamp_ns

        if self._start_pending:
            self._start_pending = False
            self._t0_ns = stamp_ns
            self._state = State.RUNNING
            self._run_peak_use = 0.0
        times_ns = stamp_ns + step_ns * np.arange(self._n_points, dtype=np.int64)
        value, rate, accel = self._target(times_ns)
        try:
            legs, leg_rates = self._platform.check_pose(value, rate, times=(times_ns - stamp_ns) / NS)
        except WorkspaceError as exc:
            self._fault(str(exc), value[:, 0] if _inside(self._platform, value[:, 0], rate[:, 0]) else None)
            value, rate, accel = self._target(times_ns)
            legs, leg_rates = self._platform.check_pose(value, rate)
        self._last_value = value[:, 0]
        if self._state in (State.RUNNING, State.STOPPING):
            self._motion_time = (stamp_ns - self._t0_ns) / NS
            if self._active.finished(self._motion_time):
                self._state = State.IDLE
                self._active = self._motion
                self.get_logger().info('motion finished: at home')
        elif self._state is State.RELEASING and stamp_ns - self._release_t0_ns >= \
                self._params['ramp_out_s'] * NS:
            self._state = State.IDLE
            self._held = np.zeros(6)
            self.get_logger().info('released: at home')
        self._run_peak_use = max(self._run_peak_use, float(np.max(self._platform.leg_use(legs[:, 0]))))
        self._publish(stamp_ns, value, rate, accel, legs[:, 0], leg_rates[:, 0])

    def _fault(self, reason: str, hold: np.ndarray | None) -> None:
        self._faults += 1
        self._last_fault = reason
        self._held = self._last_value.copy() if hold is None else hold.copy()
        self._state = State.FAULTED
        self.get_logger().error(f'workspace fault, holding the last valid pose: {reason}')

    def _publish(self, stamp_ns: int, value: np.ndarray, rate: np.ndarray, accel: np.ndarray,
                 legs: np.ndarray, leg_rates: np.ndarray) -> None:
        """Publish the look-ahead and the legs as CDR bytes (``pantilt_runtime.cdr``).

        rclpy's own path (message objects, then their conversion in ``publish``) cost the node, alone at
        100 Hz with the default 26 points, 18.7 % of a core against 17.4 % now (docs/hardware.md, fifth
        series); the rest is the workspace check and the waveform.
        """
        sec, nanosec = divmod(stamp_ns, NS)
        q = quaternion_from_euler(value[3], value[4], value[5])
        transforms = np.vstack([value[:3], q]).T.tolist()
        rates, accels = rate.T.tolist(), accel.T.tolist()
        points = [cdr.TrajectoryPoint((transforms[k],), (rates[k],), (accels[k],), offset)
                  for k, offset in enumerate(self._offsets)]
        self._pub_motion.publish(cdr.multi_dof_joint_trajectory(sec, nanosec, self._params['frame_id'],
                                                                BASE_JOINTS, points))
        self._pub_legs.publish(cdr.joint_state(sec, nanosec, '', LEG_NAMES, legs.tolist(), leg_rates.tolist(),
                                               ()))
        self._published += 1

    def _publish_diagnostics(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        rate = math.nan
        if self._diag_clock_ns is not None and now_ns > self._diag_clock_ns:
            rate = (self._published - self._diag_count) / ((now_ns - self._diag_clock_ns) / NS)
        self._diag_clock_ns, self._diag_count = now_ns, self._published
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: stewart platform'
        status.hardware_id = 'stewart_platform'
        if self._state in (State.FAULTED, State.RELEASING):
            status.level = DiagnosticStatus.ERROR
            status.message = f'workspace fault, holding the last valid pose: {self._last_fault}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = self._state.value
        values = {
            'state': self._state.value,
            'running': str(self._state in (State.RUNNING, State.STOPPING)).lower(),
            'rate_hz': f'{rate:.2f}',
            'rate_setpoint_hz': f'{self._params["rate_hz"]:g}',
            'motion_time_s': f'{self._motion_time:.3f}',
            'published': str(self._published),
            'skipped_grid_steps': str(self._skipped),
            'faults': str(self._faults),
            'last_fault': self._last_fault,
            'peak_leg_use_pct': f'{100.0 * self._run_peak_use:.2f}',
            'checked_peak_leg_use_pct': f'{100.0 * self._check.peak_leg_use:.2f}',
            'checked_peak_leg_speed_mps': f'{self._check.peak_leg_speed:.4f}',
            'checked_horizon_s': f'{self._check.horizon:g}',
            'waveform': str(self._params['waveform']),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [status]
        self._pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """Run the node; exit code 1 (and the reason logged) when its parameters are invalid."""
    return run_node(DisturbanceNode, args, name='disturbance', what='invalid configuration',
                    config_errors=(ConfigError,))


if __name__ == '__main__':
    sys.exit(main())
