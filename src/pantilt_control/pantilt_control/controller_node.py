"""The ``controller`` node: ASC (eqs. 6–25) or feedback AVC with FxLMS (eqs. 26–27) on the vision error.

Inputs ``/vision/target_angles`` (x = y = NaN: target lost at that stamp), ``/vision/target_found`` and
``/pantilt/joint_states`` (buffered; the joint angle is interpolated at each image stamp). The control law
runs once per vision sample on the sample's own capture stamp. ``/pantilt/effort_command`` ([pan, tilt] N·m)
is published after each vision sample and after each joint-state sample (the AVC's inner position loop;
the ASC's held torque, which keeps the hardware watchdog fed), followed by the lock-step ack
``/control/processed``. Estimates on ``/control/{m_hat,d_hat,s,u}``, health on ``/diagnostics``.

Safety: while the target is lost or an input is stale (older than ``input_timeout_s``), adaptation is frozen
and the output is safe. Target lost (the tracker says so): both laws hold the joints, the ASC at the angle
that centred the target last (``asc.lost_hold_hz``; 0 = zero torque), the AVC's inner loop at the last
joint angle. Vision stale (no frames): zero torque for the ASC, the AVC's hold; with stale joint states (no
feedback to hold with) both put out zero torque. Non-finite messages are
dropped and counted. ``controller`` can be switched at run time (the new law starts from its reset state;
the AVC starts by holding the current joint angle, so no torque step), ``~/enable`` turns control on/off.
With ``state_file`` set, the ASC's adapted state is saved every ``state_save_period_s`` and a restarted node
goes on from it (``law_state.py``: same parameters, at most ``state_max_age_s`` old); the AVC, whose
warm-up re-locks it in seconds, starts from its reset state. ``controller`` is dynamically typed so that
``-p controller:=off`` works: that value is YAML, where a bare
``off`` is the boolean false, which the node reads as ``'off'``; any other non-string value is refused with
the reason (``controller_kind``).
"""

from __future__ import annotations

import array
import math
import os
import re
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from pantilt_runtime.main import run_node
from pantilt_runtime.parameters import ParameterRefusals, ParameterSpec, declare_parameters
from pantilt_runtime.realtime import declare_thread_priority
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, Header
from std_srvs.srv import SetBool

from pantilt_control.asc import ASC_PRESETS, AdaptiveSlidingController, AscParameters
from pantilt_control.fxlms import AVC_PRESETS, AvcParameters, FeedbackAvc
from pantilt_control.inner_loop import InnerLoopParameters
from pantilt_control.law_state import (
    LawState,
    LawStateError,
    fingerprint,
    load_law_state,
    save_law_state,
    usable_age,
)
from pantilt_control.safety import InputCheck, JointStateBuffer, classify_angles, is_stale
from pantilt_control.sysid import SysIdError, load_secondary_path
from pantilt_runtime import cdr, trace

CONTROLLERS = ('asc', 'avc', 'off')
#: An input stamped further ahead of the node's clock than this is dropped: no sample of this loop (one
#: accepted would make every later one look out of order), s.
FUTURE_STAMP_S = 1.0
#: Eq. 5's angles atan(x/λ) lie within ±π/2; anything at or beyond is no image angle, rad.
IMAGE_ANGLE_LIMIT_RAD = math.pi / 2
#: A joint angle beyond one turn or a rate beyond this is no pan/tilt sample (rad, rad/s).
JOINT_ANGLE_LIMIT_RAD = 2.0 * math.pi
JOINT_RATE_LIMIT_RAD_S = 1000.0
JOINT_NAMES = ('pan', 'tilt')
#: A frame arriving input_timeout_s later than the quickest of the last this many frames is late: not fed
#: to the law.
LATE_WINDOW_FRAMES = 50
#: ASC: a frame this many periods overdue is taken as lost; up to EXTRAPOLATE_MAX_FRAMES in a row, the torque
#: goes on along the line through the last two frames' instead of being held two periods (yaw 0.5 Hz across
#: two namespaces: 25 -> 29 dB at 1 % loss, 17-22 -> 24 dB at 5 %; docs/reliability.md).
OVERDUE_FRAMES = 1.5
EXTRAPOLATE_MAX_FRAMES = 2
ESTIMATE_TOPICS = ('m_hat', 'd_hat', 's', 'u')

#: Ranges of the numeric fields, (low, high); fields not listed get [0, 1e12].
_RANGES: dict[str, tuple[float, float]] = {
    'avc.step_size': (0.0, 1e6), 'avc.leakage': (0.0, 0.999), 'avc.taps': (1, 4096),
    'avc.tap_spacing': (0, 1000), 'avc.baseline_frames': (1, 100000), 'avc.saturation_frames': (1, 100000),
    'avc.warmup_taps': (0, 100000),
    'inner.coupling_nominal': (-0.99, 0.99), 'asc.n_terms': (1, 1001), 'asc.tone_slots': (1, 64),
    'asc.dac_bits': (0, 32), 'asc.lost_hold_hz': (0.0, 50.0), 'state_save_period_s': (0.1, 3600.0),
    'state_max_age_s': (0.0, 86400.0),
}


class ControllerConfigError(ValueError):
    """Parameters the node cannot run with (the message is the reason)."""


def controller_kind(value: Any) -> str:
    """The law named by the ``controller`` parameter's value.

    ``controller`` is dynamically typed: ``-p controller:=off`` is YAML, so the bare word ``off`` arrives
    as the boolean false, which is read as ``'off'``. Any other non-string value is refused.

    Raises:
        ControllerConfigError: not one of ``CONTROLLERS`` (nor the boolean false).
    """
    if value is False:
        return 'off'
    if isinstance(value, str) and value in CONTROLLERS:
        return value
    raise ControllerConfigError(
        f'controller: one of {CONTROLLERS} expected (the YAML boolean false counts as off), got {value!r}')


def field_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` entries of a dataclass's Google-style docstring, by field name."""
    doc = cls.__doc__ or ''
    out: dict[str, str] = {}
    if 'Attributes:' not in doc:
        return out
    body = doc.split('Attributes:', 1)[1]
    current = None
    for line in body.splitlines():
        match = re.match(r'^\s{4,8}(\w+): (.*)$', line)
        if match and match.group(1) in {f.name for f in fields(cls)}:
            current = match.group(1)
            out[current] = match.group(2).strip()
        elif current and line.strip():
            out[current] += ' ' + line.strip()
        elif not line.strip() and current:
            continue
    return out


def _resolve_model_file(name: str) -> Path:
    """A model file path: as given, or under $PANTILT_WS/config, or the package's share/config."""
    path = Path(os.path.expandvars(os.path.expanduser(name)))
    if path.is_absolute() or path.is_file():
        return path
    candidates = []
    ws = os.environ.get('PANTILT_WS')
    if ws:
        candidates.append(Path(ws) / 'config' / path)
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory('pantilt_control')) / 'config' / path)
    except Exception:
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    return path


class ControllerNode(ParameterRefusals, Node):
    """ROS façade over the ASC and the feedback AVC (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare the parameters, build the control law, create the interfaces.

        Raises:
            ControllerConfigError: invalid parameters at start (the reason is the message).
        """
        super().__init__('controller', **kwargs)
        self._trace = trace.recorder(self.get_name())   # None unless PANTILT_TRACE_DIR is set
        declare_thread_priority(self)
        self._declare_parameters()
        values = self._current_values()
        self._law_kind, self._law, self._model_path = self._build(values)   # may raise
        self._apply_values(values)
        self._state_file = str(self.get_parameter('state_file').value)
        self._state_period = float(self.get_parameter('state_save_period_s').value)
        self._state_max_age = float(self.get_parameter('state_max_age_s').value)
        self._fingerprint = self._law_fingerprint()
        self._saved_state: LawState | None = None     # what a restart left, until the first sample
        self._warm_start = 'off' if not self._state_file else 'no saved state used'
        self._fed_stamp: float | None = None          # the last sample the law was fed, s
        self._saved_stamp: float | None = None
        self._state_saves = 0
        self._state_save_errors = 0
        self._load_saved_state()

        self._buffer = JointStateBuffer(horizon_s=2.0)
        self._found_flag: bool | None = None
        self._last_image_t: float | None = None
        self._vision_receipt: float | None = None
        self._js_receipt: float | None = None
        self._last_q: np.ndarray | None = None
        self._holding = False
        self._torque = np.zeros(2)
        self._state = 'waiting'
        self._counts = {name: 0 for name in (
            'images', 'joint_states', 'dropped_angles', 'dropped_joint_states', 'dropped_found',
            'out_of_order_angles',
            'out_of_order_joint_states', 'lost_frames', 'stale_vision', 'stale_joint_states', 'switches',
            'time_resets', 'missed_frames', 'late_frames', 'extrapolated_frames')}
        self._compute = {'sum': 0.0, 'max': 0.0, 'n': 0}
        self._rate_mark = (time.monotonic(), 0, 0)
        self._loss_mark = (0, 0, 0)   # images, missed_frames, late_frames at the last diagnostics
        self._order_mark: int | None = None   # out-of-order inputs at the last time reset (None: none yet)
        # ages (receipt - stamp) of the latest frames: the least is the loop's usual latency plus the offset
        # between the stamps' clock and the node's (a simulator behind the wall clock, another host's)
        self._frame_ages: deque[float] = deque(maxlen=LATE_WINDOW_FRAMES)
        # ASC: (receipt, stamp, torque) of the last two frames fed, and how far the torque was extrapolated
        self._u_history: deque[tuple[float, float, np.ndarray]] = deque(maxlen=2)
        self._extrapolated = 0

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._pub_effort = self.create_publisher(Float64MultiArray, '/pantilt/effort_command', qos)
        self._pub_processed = self.create_publisher(Header, '/control/processed', qos)
        self._pub_estimates = {
            name: self.create_publisher(Float64MultiArray, f'/control/{name}', QoSProfile(depth=10))
            for name in ESTIMATE_TOPICS
        }
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', QoSProfile(depth=10))
        # The inputs best effort (compatible with reliable publishers): a reliable reader holds every later
        # sample back until a lost one is resent, 0.1-0.9 s on a lossy link, then hands the law the whole
        # stale burst (issue 15: 5 % loss took the loop from 43 dB to -7 dB); a lost sample is missed and
        # counted (missed_frames), never late.
        inputs = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        # found before angles: the tracker publishes them in this order, and an executor serves the ready
        # subscriptions of one wait in creation order, so a frame's flag is in before its angles
        self.create_subscription(Bool, '/vision/target_found', self._on_found, inputs, raw=True)
        self.create_subscription(Vector3Stamped, '/vision/target_angles', self._on_angles, inputs, raw=True)
        self.create_subscription(JointState, '/pantilt/joint_states', self._on_joint_states, inputs,
                                 raw=True)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._parameters_set)
        self.create_timer(1.0 / self._diag_rate, self._on_diagnostics_timer)
        if self._state_file:
            self.create_timer(self._state_period, self._save_state)
        # time going back (a simulator restarted under the node): forget every stamp, restart the law
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=False),
            post_callback=self._on_time_jump)
        self.get_logger().info(
            f'controller={self._law_kind} preset={self._preset} enabled={self._enabled}'
            + (f' model_file={self._model_path}' if self._model_path else ''))

    # -- parameters ---------------------------------------------------------------------------------
    def _declare(self, name: str, default: Any, description: str, *, read_only: bool = False,
                 dynamic_typing: bool = False) -> None:
        """Declare one parameter; a number gets its ``_RANGES`` range ([0, 1e12] when not listed)."""
        numeric = isinstance(default, int | float) and not isinstance(default, bool)
        bounds = _RANGES.get(name, (0.0, 1e12)) if numeric else None
        self._names += declare_parameters(self, [ParameterSpec(name, default, description, bounds,
                                                               read_only=read_only,
                                                               dynamic_typing=dynamic_typing)])

    def _declare_parameters(self) -> None:
        self._names: list[str] = []
        self._declare('controller', 'asc', 'control law: asc (adaptive sliding control, eqs. 6-25), avc '
                      '(feedback AVC with FxLMS, eqs. 26-27) or off (zero torque); switchable at run time; '
                      'the YAML boolean false (a bare -p controller:=off) counts as off',
                      dynamic_typing=True)
        self._declare('preset', 'default', 'parameter preset the asc.* / avc.* defaults come from: '
                      f'ASC {sorted(ASC_PRESETS)}, AVC {sorted(AVC_PRESETS)} (a name the other law lacks '
                      'gives that law its default)', read_only=True)
        preset = str(self.get_parameter('preset').value)
        if preset not in ASC_PRESETS and preset not in AVC_PRESETS:
            raise ControllerConfigError(
                f'preset: {preset!r} is neither an ASC preset {sorted(ASC_PRESETS)} nor an AVC preset '
                f'{sorted(AVC_PRESETS)}')
        self._preset = preset
        self._declare('enabled', True, 'control on (false: zero torque, the law is reset when it turns on)')
        self._declare('model_file', 'avc_secondary_path_10hz.yaml',
                      'AVC secondary-path model (YAML of pantilt identify); relative names are looked up in '
                      '$PANTILT_WS/config and the package share/config; must match frame_rate_hz')
        self._declare('frame_rate_hz', 10.0, 'expected vision frame rate, Hz (the AVC model must have been '
                      'identified at this rate)')
        self._declare('image_sign', [1.0, -1.0], 'x̃_k = image_sign_k · image angle_k, maps eq. 5 angles to '
                      'camera pointing errors [pan, tilt] (each ±1; docs/architecture.md)')
        self._declare('input_timeout_s', 0.5, 'an input (vision, joint states) older than this is stale: '
                      'adaptation frozen, output safe, s')
        self._declare('diagnostics_rate_hz', 1.0, '/diagnostics publishing rate, Hz', read_only=True)
        self._declare('state_file', '', 'ASC: file the adapted state is saved to and a restarted node goes '
                      'on from (same parameters; a pickle: keep it where only you can write); empty: off',
                      read_only=True)
        self._declare('state_save_period_s', 1.0, 'period of the state saves, s', read_only=True)
        self._declare('state_max_age_s', 30.0, 'a saved state older than this at the first sample is not '
                      'used, s', read_only=True)
        asc_base = ASC_PRESETS.get(preset, ASC_PRESETS['default'])
        docs = field_docs(AscParameters)
        for f in fields(AscParameters):
            self._declare(f'asc.{f.name}', getattr(asc_base, f.name), 'ASC: ' + docs.get(f.name, f.name))
        avc_base = AVC_PRESETS.get(preset, AVC_PRESETS['default'])
        docs = field_docs(AvcParameters)
        for f in fields(AvcParameters):
            self._declare(f'avc.{f.name}', getattr(avc_base, f.name), 'AVC: ' + docs.get(f.name, f.name))
        docs = field_docs(InnerLoopParameters)
        inner = InnerLoopParameters()
        for f in fields(InnerLoopParameters):
            self._declare(f'inner.{f.name}', getattr(inner, f.name),
                          'AVC inner position loop: ' + docs.get(f.name, f.name))

    def _current_values(self) -> dict[str, Any]:
        return {name: self.get_parameter(name).value for name in self._names}

    @staticmethod
    def _group(values: dict[str, Any], prefix: str) -> dict[str, Any]:
        out = {}
        for name, value in values.items():
            if name.startswith(prefix):
                is_array = isinstance(value, list | tuple | array.array)
                out[name[len(prefix):]] = tuple(value) if is_array else value
        return out

    def _build(self, values: dict[str, Any]) -> tuple[str, Any, Path | None]:
        """The law for ``values`` (all parameters), or ControllerConfigError with the reason."""
        kind = controller_kind(values['controller'])
        sign = list(values['image_sign'])
        if len(sign) != 2 or any(abs(float(s)) != 1.0 for s in sign):
            raise ControllerConfigError(f'image_sign: two values of ±1 expected, got {sign!r}')
        if not (values['input_timeout_s'] > 0.0):
            raise ControllerConfigError(f'input_timeout_s: > 0 expected, got {values["input_timeout_s"]!r}')
        if not (values['frame_rate_hz'] > 0.0):
            raise ControllerConfigError(f'frame_rate_hz: > 0 expected, got {values["frame_rate_hz"]!r}')
        try:
            asc = AscParameters.from_mapping(self._group(values, 'asc.'))
        except (ValueError, TypeError) as exc:
            raise ControllerConfigError(f'asc: {exc}') from exc
        try:
            avc = AvcParameters(**self._group(values, 'avc.'))
            inner = InnerLoopParameters(**self._group(values, 'inner.'))
        except (ValueError, TypeError) as exc:
            raise ControllerConfigError(f'avc: {exc}') from exc
        if kind == 'asc':
            return kind, AdaptiveSlidingController(asc), None
        if kind == 'off':
            return kind, None, None
        path = _resolve_model_file(str(values['model_file']))
        try:
            models = load_secondary_path(path, sample_rate_hz=float(values['frame_rate_hz']))
            law = FeedbackAvc(avc, models, inner)
        except (SysIdError, ValueError) as exc:
            raise ControllerConfigError(f'model_file: {exc}') from exc
        return kind, law, path

    def _apply_values(self, values: dict[str, Any]) -> None:
        self._enabled = bool(values['enabled'])
        self._sign = np.asarray(values['image_sign'], dtype=float)
        self._timeout = float(values['input_timeout_s'])
        self._diag_rate = float(values['diagnostics_rate_hz'])
        self._frame_rate = float(values['frame_rate_hz'])

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        values = self._current_values()
        for p in params:
            if p.name not in values:
                continue
            values[p.name] = p.value
        try:
            self._pending_build = self._build(values)
        except ControllerConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _parameters_set(self, params: list[Parameter]) -> None:
        names = {p.name for p in params}
        values = self._current_values()
        was_enabled = self._enabled
        self._apply_values(values)
        if names - {'enabled', 'image_sign', 'input_timeout_s'}:
            kind, law, path = self._pending_build
            if kind != self._law_kind:
                self._counts['switches'] += 1
            self._law_kind, self._law, self._model_path = kind, law, path
            self._fingerprint = self._law_fingerprint()
            if self._saved_state is not None and self._saved_state.fingerprint != self._fingerprint:
                self._drop_saved_state('the law was rebuilt with other parameters')
            self._start_law()
            self.get_logger().info(f'controller={kind} (re)started: {sorted(names)} changed')
        elif self._enabled and not was_enabled:
            self._start_law()
        if 'enabled' in names:
            self.get_logger().info(f'control {"enabled" if self._enabled else "disabled"}')

    def _start_law(self) -> None:
        """Reset the law; the AVC starts by holding the current joint angle (bumpless)."""
        if self._law is None:
            return
        self._law.reset()
        self._holding = False
        self._u_history.clear()
        if isinstance(self._law, FeedbackAvc):
            latest = self._buffer.latest
            if latest is not None:
                self._law.inner.command(latest.angle, latest.rate, latest.t)
                self._law.hold(latest.angle)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        result = self.set_parameters([Parameter('enabled', Parameter.Type.BOOL, bool(request.data))])[0]
        response.success = result.successful
        response.message = ('control enabled' if request.data else 'control disabled') if result.successful \
            else result.reason
        return response

    # -- inputs -------------------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def _stamp(sec: int, nanosec: int) -> float:
        return sec + nanosec * 1e-9

    # the inputs come as serialised bytes, read without building rclpy messages (docs/latency.md); bytes
    # that are no message of the type are dropped and counted
    def _read(self, reader: Callable[[bytes], Any], data: bytes, counter: str) -> Any:
        """``reader(data)``, or None when the bytes are no such message (counted in ``counter``)."""
        try:
            return reader(data)
        except cdr.CdrError as exc:
            self._counts[counter] += 1
            self.get_logger().warning(f'message dropped: {exc}', throttle_duration_sec=5.0)
            return None

    def _on_found(self, data: bytes) -> None:
        found = self._read(cdr.read_bool, data, 'dropped_found')
        if found is not None:
            self._found_flag = found

    def _on_angles(self, data: bytes) -> None:
        msg = self._read(cdr.read_vector3_stamped, data, 'dropped_angles')
        if msg is None:
            return
        if self._trace is not None:
            self._trace.mark('angles_received', msg.sec * 1_000_000_000 + msg.nanosec)
        self._counts['images'] += 1
        t_img = self._stamp(msg.sec, msg.nanosec)
        check = classify_angles(msg.x, msg.y)
        if check is InputCheck.VALID and max(abs(msg.x), abs(msg.y)) >= IMAGE_ANGLE_LIMIT_RAD:
            check = InputCheck.MALFORMED
        if check is not InputCheck.MALFORMED and t_img > self._now() + FUTURE_STAMP_S:
            check = InputCheck.MALFORMED
        if check is InputCheck.MALFORMED:
            self._counts['dropped_angles'] += 1
            self._publish_command(self._torque, msg.sec, msg.nanosec, 'image')
            return
        if self._last_image_t is not None and t_img <= self._last_image_t:
            self._counts['out_of_order_angles'] += 1
            self._publish_command(self._torque, msg.sec, msg.nanosec, 'image')
            return
        if self._last_image_t is not None:
            # frames that never came (lost on the way): the stamps jump by more than one period
            periods = round((t_img - self._last_image_t) * self._frame_rate)
            self._counts['missed_frames'] += max(0, periods - 1)
        self._last_image_t = t_img
        now = self._now()
        age = now - t_img
        usual = min(self._frame_ages, default=age)
        self._frame_ages.append(age)
        if age - usual > self._timeout:
            # input_timeout_s later than the usual frame (held up on the way): the law is not fed the past
            self._counts['late_frames'] += 1
            self._publish_command(self._torque, msg.sec, msg.nanosec, 'image')
            return
        self._vision_receipt = now
        found = check is InputCheck.VALID and self._found_flag is not False
        if not found:
            self._counts['lost_frames'] += 1
        if self._law is None or not self._enabled:
            self._state = 'off' if self._law is None else 'disabled'
            self._publish_command(np.zeros(2), msg.sec, msg.nanosec, 'image')
            return
        if is_stale(self._js_receipt, now, self._timeout):
            self._state = 'joint_states_stale'
            self._publish_command(np.zeros(2), msg.sec, msg.nanosec, 'image')
            return
        if self._saved_state is not None:
            self._take_saved_state(t_img)
        q = self._buffer.angle_at(t_img)
        q = np.full(2, np.nan) if q is None else q
        error = self._sign * np.array([msg.x, msg.y]) if found else np.full(2, np.nan)
        start = time.perf_counter()
        torque = np.asarray(self._law.update(t_img, error, q, found), dtype=float)
        elapsed = time.perf_counter() - start
        self._fed_stamp = t_img
        self._compute['sum'] += elapsed
        self._compute['n'] += 1
        self._compute['max'] = max(self._compute['max'], elapsed)
        self._holding = False
        self._state = 'running' if found else 'target_lost'
        if self._diverged():
            self._state = 'diverged'
        if not np.all(np.isfinite(torque)):
            torque = np.zeros(2)
        self._remember_torque(now, t_img, found)
        self._publish_command(torque, msg.sec, msg.nanosec, 'image')
        # the estimates and deferred work after the command and its ack: off the image → command path
        if hasattr(self._law, 'after_update'):
            self._law.after_update()
        for name in ESTIMATE_TOPICS:
            value = self._law.estimates.get(name)
            if value is not None:
                self._pub_estimates[name].publish(Float64MultiArray(data=[float(v) for v in value]))

    def _remember_torque(self, receipt: float, stamp: float, found: bool) -> None:
        """Keep the ASC's torque of a frame just fed (the law's own u, before its D/A modulator)."""
        u = self._law.estimates.get('u') if isinstance(self._law, AdaptiveSlidingController) else None
        if not found or u is None or self._diverged():
            self._u_history.clear()
        else:
            self._u_history.append((receipt, stamp, np.asarray(u, dtype=float).copy()))
        self._extrapolated = 0

    def _extrapolated_torque(self, now: float) -> np.ndarray | None:
        """ASC, the next frame lost (``OVERDUE_FRAMES`` periods late): the torque along its line, else None.

        At most ``EXTRAPOLATE_MAX_FRAMES`` periods on; after that the held torque, until the input goes stale.
        Not with ``asc.inner_feedforward``: the law's own ``inner_command`` then follows the basis between
        frames, which is exact for the d̂ term where a line is not.
        """
        follows_basis = getattr(getattr(self._law, 'params', None), 'inner_feedforward', False)
        if len(self._u_history) < 2 or follows_basis:
            return None
        (_, t0, u0), (receipt, t1, u1) = self._u_history
        late = (now - receipt) * self._frame_rate
        periods = int(late - OVERDUE_FRAMES + 1.0)
        if periods < 1 or late >= EXTRAPOLATE_MAX_FRAMES + OVERDUE_FRAMES:
            return None
        if periods > self._extrapolated:
            self._counts['extrapolated_frames'] += periods - self._extrapolated
            self._extrapolated = periods
        return u1 + periods * (u1 - u0) / max((t1 - t0) * self._frame_rate, 1.0)

    def _joint_indices(self, msg: cdr.JointStateView) -> tuple[int, int] | None:
        if all(name in msg.name for name in JOINT_NAMES):
            return msg.name.index('pan'), msg.name.index('tilt')
        if not msg.name and len(msg.position) >= 2:
            return 0, 1
        return None

    def _on_joint_states(self, data: bytes) -> None:
        msg = self._read(cdr.read_joint_state, data, 'dropped_joint_states')
        if msg is None:
            return
        self._counts['joint_states'] += 1
        idx = self._joint_indices(msg)
        ok = idx is not None and len(msg.position) > max(idx) and (
            not msg.name or len(msg.position) == len(msg.name))
        ok = ok and self._stamp(msg.sec, msg.nanosec) <= self._now() + FUTURE_STAMP_S
        if ok:
            q = np.array([msg.position[idx[0]], msg.position[idx[1]]], dtype=float)
            if len(msg.velocity) > max(idx):
                qd = np.array([msg.velocity[idx[0]], msg.velocity[idx[1]]], dtype=float)
            else:
                qd = self._rate_from_buffer(self._stamp(msg.sec, msg.nanosec), q)
            ok = bool(np.all(np.abs(q) <= JOINT_ANGLE_LIMIT_RAD)
                      and np.all(np.abs(qd) <= JOINT_RATE_LIMIT_RAD_S))
        if not ok:
            self._counts['dropped_joint_states'] += 1
            self._publish_command(self._torque, msg.sec, msg.nanosec, 'joint_states')
            return
        t_js = self._stamp(msg.sec, msg.nanosec)
        if not self._buffer.add(t_js, q, qd):
            self._counts['out_of_order_joint_states'] += 1
            self._publish_command(self._torque, msg.sec, msg.nanosec, 'joint_states')
            return
        now = self._now()
        self._js_receipt = now
        self._last_q = q
        if self._law is None or not self._enabled:
            self._publish_command(np.zeros(2), msg.sec, msg.nanosec, 'joint_states')
            return
        if is_stale(self._vision_receipt, now, self._timeout):
            if self._vision_receipt is not None:
                self._state = 'vision_stale'
            torque = self._safe_output(t_js, q, qd)
        else:
            torque = self._extrapolated_torque(now)
            if torque is None:
                torque = np.asarray(self._law.inner_command(t_js, q, qd), dtype=float)
        if not np.all(np.isfinite(torque)):
            torque = np.zeros(2)
        self._publish_command(torque, msg.sec, msg.nanosec, 'joint_states')

    # -- the saved state (law_state.py) ---------------------------------------------------------------
    def _law_fingerprint(self) -> str | None:
        """The fingerprint of the law just built, for the kinds whose state is saved (the ASC).

        None when ``state_file`` is off: a node without it does not pickle its law at start.
        """
        if not self._state_file or not isinstance(self._law, AdaptiveSlidingController):
            return None
        return fingerprint(self._law)

    def _load_saved_state(self) -> None:
        if self._fingerprint is None:
            return
        try:
            self._saved_state = load_law_state(self._state_file, self._law_kind, self._fingerprint)
        except LawStateError as exc:
            self._warm_start = f'not used: {exc}'
            self.get_logger().info(f'state_file: starting from the reset state ({exc})')
            return
        self._warm_start = 'pending: waiting for the first sample'

    def _take_saved_state(self, t_img: float) -> None:
        """At the first sample: go on from the saved law if it is recent enough (else the reset one)."""
        saved, self._saved_state = self._saved_state, None
        why_not = usable_age(saved, t_img, self._state_max_age)
        if why_not is not None:
            self._warm_start = f'not used: {why_not}'
            self.get_logger().info(f'state_file: starting from the reset state (saved state {why_not})')
            return
        self._law = saved.law
        self._u_history.clear()
        self._warm_start = f'yes: went on from the state of {t_img - saved.stamp_s:.1f} s before'
        self.get_logger().info(f'state_file: {self._warm_start} ({self._state_file})')

    def _drop_saved_state(self, why: str) -> None:
        if self._saved_state is not None:
            self._saved_state = None
            self._warm_start = f'not used: {why} before the first sample'

    def _save_state(self) -> None:
        """Save the law if it was fed since the last save (timer; also at destroy)."""
        if (self._fingerprint is None or self._fed_stamp is None or self._fed_stamp == self._saved_stamp
                or self._diverged()):
            return
        try:
            save_law_state(self._state_file, LawState(self._law_kind, self._fingerprint, self._fed_stamp,
                                                      self._law))
        except OSError as exc:
            self._state_save_errors += 1
            self.get_logger().warning(f'state_file: saving failed ({exc})', throttle_duration_sec=30.0)
            return
        self._saved_stamp = self._fed_stamp
        self._state_saves += 1

    def destroy_node(self) -> None:
        """Save the law's state a last time (``state_file``), then destroy the node."""
        if getattr(self, '_state_file', ''):
            self._save_state()
        super().destroy_node()

    def _on_time_jump(self, jump: Any) -> None:
        """The clock went back: every stamp and receipt is forgotten, the law restarts, torque zero."""
        self._counts['time_resets'] += 1
        self._order_mark = self._out_of_order()
        self._buffer.clear()
        self._last_image_t = None
        self._vision_receipt = None
        self._js_receipt = None
        self._last_q = None
        self._torque = np.zeros(2)
        self._state = 'waiting'
        self._start_law()
        self.get_logger().warning('time jumped back: inputs forgotten, the law restarted from its reset '
                                  'state')

    def _out_of_order(self) -> int:
        return self._counts['out_of_order_angles'] + self._counts['out_of_order_joint_states']

    def _rate_from_buffer(self, t: float, q: np.ndarray) -> np.ndarray:
        latest = self._buffer.latest
        if latest is None or t <= latest.t:
            return np.zeros(2)
        return (q - latest.angle) / (t - latest.t)

    def _safe_output(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Vision stale: ASC zero torque; AVC holds the joint angle (adaptation frozen: no update runs)."""
        if not self._holding:
            if self._vision_receipt is not None:   # not counted before the first frame
                self._counts['stale_vision'] += 1
            if isinstance(self._law, FeedbackAvc):
                self._law.hold(q)
            self._holding = True
        if isinstance(self._law, FeedbackAvc):
            return np.asarray(self._law.inner_command(t, q, qd), dtype=float)
        return np.zeros(2)

    def _diverged(self) -> bool:
        return bool(getattr(self._law, 'diverged', False))

    # -- outputs ------------------------------------------------------------------------------------
    def _publish_command(self, torque: np.ndarray, sec: int, nanosec: int, frame_id: str) -> None:
        """The effort command, then its ack for the input stamped (sec, nanosec) of kind ``frame_id``."""
        self._torque = np.asarray(torque, dtype=float)
        # as bytes: no rclpy message built on the input → command path (docs/latency.md)
        self._pub_effort.publish(cdr.float64_multi_array(self._torque.tolist()))
        if self._trace is not None and frame_id == 'image':
            self._trace.mark('command_published', sec * 1_000_000_000 + nanosec)
        self._pub_processed.publish(cdr.header(sec, nanosec, frame_id))

    def diagnostics(self) -> DiagnosticStatus:
        """The node's status now (also published on /diagnostics)."""
        now_wall = time.monotonic()
        mark_t, mark_images, mark_js = self._rate_mark
        span = max(now_wall - mark_t, 1e-9)
        vision_rate = (self._counts['images'] - mark_images) / span
        js_rate = (self._counts['joint_states'] - mark_js) / span
        self._rate_mark = (now_wall, self._counts['images'], self._counts['joint_states'])
        now = self._now()
        if self._law is not None and self._enabled:
            if is_stale(self._js_receipt, now, self._timeout) and self._js_receipt is not None:
                self._state = 'joint_states_stale'
            elif is_stale(self._vision_receipt, now, self._timeout) and self._vision_receipt is not None:
                self._state = 'vision_stale'
        saturation = int(getattr(self._law, 'saturation_count', 0) or 0)
        n = self._compute['n']
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: control law'
        status.hardware_id = 'pantilt'
        bad = self._state in ('diverged', 'joint_states_stale', 'vision_stale')
        status.level = DiagnosticStatus.ERROR if self._state == 'diverged' else (
            DiagnosticStatus.WARN if bad or self._state == 'target_lost' else DiagnosticStatus.OK)
        status.message = self._state
        counts = self._counts
        images, missed, late = counts['images'], counts['missed_frames'], counts['late_frames']
        lost = (missed - self._loss_mark[1]) + (late - self._loss_mark[2])
        expected = (images - self._loss_mark[0]) + (missed - self._loss_mark[1])
        self._loss_mark = (images, missed, late)
        if lost and status.level == DiagnosticStatus.OK:
            status.level = DiagnosticStatus.WARN
            status.message = (f'{self._state}: {lost} of {expected} vision samples lost or late '
                              f'in {span:.1f} s')
        values = {
            'controller': self._law_kind, 'preset': self._preset, 'enabled': self._enabled,
            'state': self._state,
            'vision_rate_hz': round(vision_rate, 2), 'joint_state_rate_hz': round(js_rate, 2),
            'compute_time_mean_ms': round(1e3 * self._compute['sum'] / n, 4) if n else 0.0,
            'compute_time_max_ms': round(1e3 * self._compute['max'], 4), 'saturation_count': saturation,
            'diverged': self._diverged(),
            'vision_loss_ratio': round(lost / expected, 4) if expected else 0.0,
            **self._counts,
            # inputs refused as out of order since the clock last jumped back: those sent on the new time
            # before this node's clock jumped are refused and counted before it (correctly: their stamps
            # are behind the clock); any after it would be stale time kept
            'out_of_order_since_time_reset': (self._out_of_order() - self._order_mark
                                              if self._order_mark is not None else 0),
            **getattr(self._law, 'estimator_counts', {}),
            'frequencies_hz': ' '.join(f'{f:.3f}' for f in getattr(self._law, 'frequencies_hz', ())),
            'state_file': self._state_file or 'off', 'warm_start': self._warm_start,
            'state_saves': self._state_saves, 'state_save_errors': self._state_save_errors,
            'clock_refused': getattr(self.executor, 'clock_refused', 0),   # pantilt_runtime's executor
        }
        reasons = getattr(self._law, 'divergence_reasons', None)
        if reasons and any(reasons):
            values['divergence'] = '; '.join(r for r in reasons if r)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        return status

    def _on_diagnostics_timer(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostics()]
        self._pub_diag.publish(msg)

    @property
    def state(self) -> str:
        """running, target_lost, vision_stale, joint_states_stale, diverged, disabled, off or waiting."""
        return self._state

    @property
    def counts(self) -> dict[str, int]:
        """The counters of /diagnostics."""
        return dict(self._counts)

    @property
    def law(self) -> Any:
        """The control law object in use (None for 'off')."""
        return self._law


def main(args: list[str] | None = None) -> int:
    """Run the node; invalid parameters at start: log the reason and exit 1."""
    return run_node(ControllerNode, args, name='controller', what='invalid parameters',
                    config_errors=(ControllerConfigError,))


if __name__ == '__main__':
    sys.exit(main())
