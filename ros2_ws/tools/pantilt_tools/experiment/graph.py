"""Run a scenario through the real node graph: processes over DDS, the simulator owning time in lock-step.

The nodes are started with the launch library (the nodes of ``ros2_ws/launch/sim_closed_loop.py``: hardware
with the ``sim`` backend, ``sim_time`` and ``lockstep``; tracker; controller; disturbance), each with its
``ros2_ws/config/<node>.yaml`` and then the scenario's values as a parameters file. The hardware node starts
unconfigured (``autostart: false``) and this runner configures and activates it through its lifecycle
services once every node is up, so sim time 0 is the same instant for all of them. A recorder node in this
process (``use_sim_time``) collects ``/sim/ground_truth`` (true pointing error), ``/vision/target_angles``
(measured), the torque commands and the controller's estimates; at ``off_s`` of sim time it switches the
controller on through its ``~/enable`` service (std_srvs/SetBool), and at the end of the run (or once
the run has clearly diverged) it stops the graph. The record is scored by the same code as in-process.

With ``rig.backend: dynamixel-emulated`` the rig is the emulated Dynamixel pan/tilt instead: the
``rig_emulator`` node (the same rig and camera parameters, behind two emulated X-series servos on a
pseudo-terminal) and the hardware node with ``backend:=dynamixel`` on that port, everything on the wall
clock, as with real servos (:func:`graph_nodes`). Time 0 of the record is the instant the hardware node is
active; the run takes as long as the scenario says.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from pantilt_runtime import cdr
from pantilt_tools.experiment.controllers import controller_parameters, tracker_parameters
from pantilt_tools.experiment.metrics import DIVERGENCE_LIMIT_RAD, Record, is_diverged
from pantilt_tools.experiment.runner import RunResult, score_record
from pantilt_tools.experiment.scenario import Scenario
from pantilt_tools.experiment.schema import dataclass_to_plain

#: Topics a ``--bag`` of a graph run records: images (300 KB each) and the base-motion look-ahead (the
#: ground truth carries the base angle) are left out, so a 120 s run makes a bag of a few MB. /diagnostics
#: is in: the Foxglove layout's control indicator reads it.
BAG_TOPICS = (
    '/sim/ground_truth',
    '/pantilt/joint_states',
    '/pantilt/effort_command',
    '/vision/target_angles',
    '/vision/target_found',
    '/vision/centroid',
    '/control/m_hat',
    '/control/d_hat',
    '/control/s',
    '/control/u',
    '/diagnostics',
    '/clock',
)
#: The controller's estimates recorded (``/control/<name>``).
ESTIMATES = ('m_hat', 'd_hat', 's', 'u')
#: How often the run loop judges the divergence of the latest ground truth, wall s.
DIVERGENCE_CHECK_PERIOD_S = 0.05
#: Look-ahead of the disturbance node's base-motion messages in sim-time graph runs, s.
LOOKAHEAD_S = 0.5
#: The same on the wall clock (live): covers the message's delivery, not skipped sim-time ticks, s; a
#: shorter message costs the disturbance and hardware nodes less CPU beside the image → command path.
LIVE_LOOKAHEAD_S = 0.05
#: The hardware node's lock-step wait limit in graph runs (wall time), s.
LOCKSTEP_TIMEOUT_S = 10.0
#: The hardware node's /clock period in graph runs (sim time), s.
CLOCK_PERIOD_S = 0.1
#: Wall-clock limits: node start-up (discovery) and the longest stall of sim time.
STARTUP_TIMEOUT_S = 30.0
STALL_TIMEOUT_S = 20.0
#: How much of the end of the run the ground truth may lack once the graph has run it (sim time), s.
RECORD_END_TOLERANCE_S = 0.1


class GraphRunError(RuntimeError):
    """The graph could not run the scenario (a node failed, start-up timed out, time stalled)."""


# -- the scenario as node parameters ----------------------------------------------------------------------


def hardware_parameters(scenario: Scenario) -> dict[str, Any]:
    """The hardware node's parameters for the scenario (``rig.*``, ``camera.*``, rates, seed)."""
    rig = dataclass_to_plain(scenario.rig)
    cam = scenario.camera
    camera = {
        key: value
        for key, value in dataclass_to_plain(cam.parameters).items()
        if key not in ('bank_frames', 'principal_point')
    }
    if cam.parameters.principal_point is not None:
        camera['principal_point'] = list(cam.parameters.principal_point)
    camera['frame_rate_hz'] = cam.rate_hz
    camera['delay_frames'] = cam.delay_frames
    if cam.occlusions:
        camera['occlusions'] = [float(v) for window in cam.occlusions for v in window]
    return {
        'autostart': False,
        # A lock-step wait that times out lets the simulator run on without the command: on a loaded
        # machine that changes the result, so the runner waits long (a real stall is caught by the runner).
        'lockstep_timeout_s': LOCKSTEP_TIMEOUT_S,
        # Lock-step on the joint states too: the inner loop's torque answers the sample it was computed
        # from, as in the harness (otherwise it lands some ms of sim time later, by machine load).
        'lockstep_joint_states': True,
        # /clock wakes every node's time source: 10 Hz of sim time instead of 100 Hz nearly doubles the
        # real-time factor (1.6 → 2.9 measured) and changes no result (lock-step orders the loop, the
        # disturbance's look-ahead covers 5 clock periods).
        'clock_period_s': CLOCK_PERIOD_S,
        'seed': scenario.seed,
        'joint_state_rate_hz': scenario.joint_state_rate_hz,
        'torque_dither': scenario.torque_dither,
        'torque_dither_hold_s': scenario.torque_dither_hold_s,
        # Lock-step pauses the simulation at every sample, so commands only land on sample instants: one
        # exact ZOH step per joint-state period gives the same trajectory as 1 ms steps (and as the
        # in-process harness, which steps from event to event) at a tenth of the simulation thread's work.
        'integration_step_s': 1.0 / scenario.joint_state_rate_hz,
        # an unset optional field (None) is left out: the node's own default is "unset"
        'rig': {k: (list(v) if isinstance(v, list | tuple) else v) for k, v in rig.items() if v is not None},
        'camera': camera,
    }


#: The emulated rig's bus in an HIL run: rate, servo IDs [pan, tilt], Present Position at joint angle 0.
HIL_BAUD = 1_000_000
HIL_IDS = (1, 2)
HIL_ZERO_POSITION_LSB = 2048
#: The Dynamixel driver's Return Delay Time in HIL runs, µs (the fastest; the driver writes it).
HIL_RETURN_DELAY_US = 0


def rig_emulator_parameters(scenario: Scenario) -> dict[str, Any]:
    """The rig emulator's parameters for the scenario: the rig and camera of :func:`hardware_parameters`."""
    sim = hardware_parameters(scenario)
    return {'seed': sim['seed'], 'rig': sim['rig'], 'camera': sim['camera'],
            'zero_position_lsb': [HIL_ZERO_POSITION_LSB] * 2}


def dynamixel_hardware_parameters(scenario: Scenario, port: str | Path) -> dict[str, Any]:
    """The hardware node's parameters for the scenario's rig behind the emulated bus at ``port``.

    The driver is set up as a user with these servos would: IDs, baud, the zero offset of the mounting,
    the model read from the servos (its datasheet torque constant), the torque limit at the servos'
    current limit (the rig's ``servo_torque_limit_nm``).
    """
    from pantilt_hw.dynamixel.control_table import POSITION_LSB_RAD

    params: dict[str, Any] = {
        'autostart': False,
        'backend': 'dynamixel',
        'joint_state_rate_hz': scenario.joint_state_rate_hz,
        'torque_dither': scenario.torque_dither,
        'torque_dither_hold_s': scenario.torque_dither_hold_s,
        'dynamixel': {
            'port': str(port), 'baud_rate': HIL_BAUD, 'ids': list(HIL_IDS), 'model': 'auto',
            'zero_offset_rad': [HIL_ZERO_POSITION_LSB * POSITION_LSB_RAD] * 2,
            'return_delay_us': HIL_RETURN_DELAY_US,
        },
    }
    limit = scenario.rig.servo_torque_limit_nm
    if limit is not None:
        params['safety'] = {'torque_limit': [float(v) for v in limit]}
    return params


def _degrees(spec: Mapping[str, Any], stem: str) -> float:
    if f'{stem}_deg' in spec:
        return float(spec[f'{stem}_deg'])
    if f'{stem}_rad' in spec:
        return math.degrees(float(spec[f'{stem}_rad']))
    return 0.0


def disturbance_parameters(scenario: Scenario, live: bool = False) -> dict[str, Any] | None:
    """The disturbance node's parameters for the scenario, or None when the base stands still.

    ``live``: for a wall-clock run (a shorter look-ahead, ``LIVE_LOOKAHEAD_S``).

    Raises:
        GraphRunError: a mix of waveform kinds the node cannot generate at once, or tones that sweep or step
            (the in-process harness's; the node has no such waveform).
    """
    if scenario.disturbance.scheduled:
        raise GraphRunError('disturbance: sweep/steps tones run in-process only (the disturbance node has '
                            'no such waveform): run without --graph')
    spec = scenario.disturbance.config()
    axes = {k: (v if isinstance(v, list) else [v]) for k, v in spec.items() if isinstance(v, list | dict)}
    moving = {axis: comps for axis, comps in axes.items() if comps and scenario.disturbance.moves(axis)}
    if not moving:
        return None
    kinds = {c.get('kind', 'tone') for comps in moving.values() for c in comps}
    ramp = float(spec.get('ramp_s', 0.0))
    params: dict[str, Any] = {
        'ramp_in_s': float(spec.get('ramp_in_s', ramp)),
        'ramp_out_s': float(spec.get('ramp_out_s', ramp)),
        'start_s': float(spec.get('start_s', 0.0)),
        'stop_s': float(spec['stop_s']) if spec.get('stop_s') is not None else 0.0,
        'check_horizon_s': max(120.0, scenario.phases.total_s),
        # Faster than real time the node's sim-time timer skips ticks (PLATFORM.md): a long look-ahead keeps
        # the base motion ahead of the lock-stepped simulator, which would otherwise stall on it.
        'lookahead_s': LIVE_LOOKAHEAD_S if live else LOOKAHEAD_S,
    }
    if kinds == {'tone'}:
        params['waveform'] = 'tones'
        params['tones'] = {'axes': sorted(moving)}
        for axis, comps in moving.items():
            params[axis] = {
                'amplitudes_deg': [_degrees(c, 'amplitude') for c in comps],
                'frequencies_hz': [float(c['frequency_hz']) for c in comps],
                'phases_deg': [_degrees(c, 'phase') for c in comps],
            }
        return params
    if kinds == {'sea'} and all(len(c) == 1 for c in moving.values()):
        first = next(iter(moving.values()))[0]
        if any(comps[0] != first for comps in moving.values()):
            raise GraphRunError('disturbance: --graph needs the same sea-state spectrum on every moving axis')
        params['waveform'] = 'sea'
        params['sea'] = {
            'axes': sorted(moving),
            'rms_deg': _degrees(first, 'rms'),
            'peak_frequency_hz': float(first['peak_frequency_hz']),
            'gamma': float(first.get('gamma', 1.0)),
            'n_tones': int(first.get('n_tones', 64)),
            'f_min_hz': float(first.get('f_min_hz') or 0.0),
            'f_max_hz': float(first.get('f_max_hz') or 0.0),
            'seed': int(first.get('seed', spec.get('seed', 0))),
        }
        return params
    raise GraphRunError(f'disturbance: --graph runs tones or one sea state, not {sorted(kinds)}')


def tracker_node_parameters(scenario: Scenario) -> dict[str, Any]:
    """The tracker node's parameters (``TrackerParameters`` fields)."""
    return dataclass_to_plain(tracker_parameters(scenario.tracker, 'tracker'))


def controller_node_parameters(scenario: Scenario) -> dict[str, Any]:
    """The controller node's parameters, starting disabled (the runner enables it at ``off_s``).

    Type, preset, ``asc.*`` / ``avc.*`` / ``inner.*`` overrides, model file, frame rate, image sign.
    """
    section = scenario.controller
    params: dict[str, Any] = {
        'controller': section.type,
        'preset': section.preset,
        'enabled': False,
        'image_sign': list(scenario.camera.image_sign),
        'frame_rate_hz': scenario.camera.rate_hz,
    }
    settings = controller_parameters(section, 'controller.params')
    if section.type == 'asc' and section.params:
        params['asc'] = _plain_overrides(section.params)
    elif section.type == 'avc':
        from pantilt_tools.experiment.identification import model_file_for

        overrides = dict(section.params)
        inner = overrides.pop('inner', None) or {}
        model = overrides.pop('model_file', '') or str(model_file_for(scenario, settings.inner))
        params['model_file'] = str(Path(model).resolve())
        if overrides:
            params['avc'] = _plain_overrides(overrides)
        if inner:
            params['inner'] = _plain_overrides(inner)
    return params


def _plain_overrides(values: Mapping[str, Any]) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, list | tuple) else v) for k, v in dict(values).items()}


# -- the recorder -----------------------------------------------------------------------------------------


class _Recorder:
    """An rclpy node in this process that records what the scores need (sim time)."""

    def __init__(self, context: Any, image_sign: tuple[float, float], sim_time: bool = True) -> None:
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self.node = Node(
            'experiment_recorder',
            context=context,
            parameter_overrides=[Parameter('use_sim_time', Parameter.Type.BOOL, sim_time)],
        )
        #: the stamp (s) that is time 0 of the record: 0 in sim time; on the wall clock, set by ``start_at``
        self.t0 = 0.0
        self.wall_clock = not sim_time
        self.sign = np.asarray(image_sign, dtype=float)
        self.truth_t: list[float] = []
        self.truth: list[tuple[float, float, float, float]] = []
        self.frame_t: list[float] = []
        self.measured: list[tuple[float, float]] = []
        self.commands: list[tuple[float, float, float]] = []
        self.estimates: dict[str, list[tuple[float, float, float]]] = {name: [] for name in ESTIMATES}
        self.sim_time = 0.0     # the latest /clock, s
        self.truth_time = 0.0   # the latest ground truth's stamp, s
        self.malformed = 0
        self._index: tuple[int, int, int, int] | None = None
        reliable = QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
        )
        n = self.node
        # raw: the CDR readers cost a fraction of rclpy's messages (this process shares the cores with
        # the graph it measures)
        n.create_subscription(JointState, '/sim/ground_truth', self._on_truth, reliable, raw=True)
        n.create_subscription(Vector3Stamped, '/vision/target_angles', self._on_angles, reliable, raw=True)
        n.create_subscription(Float64MultiArray, '/pantilt/effort_command', self._on_command, reliable,
                             raw=True)
        from diagnostic_msgs.msg import DiagnosticArray

        self.diagnostics: dict[str, dict[str, str]] = {}
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, QoSProfile(depth=50))
        n.create_subscription(
            Clock, '/clock', self._on_clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        for name in self.estimates:
            n.create_subscription(Float64MultiArray, f'/control/{name}', self._estimate(name), reliable,
                                 raw=True)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            self.diagnostics[status.name] = {'message': status.message, **values}

    def start_at(self, t0: float) -> None:
        """Wall clock: the record's time 0 is ``t0`` (s, the stamps' clock); what came before is dropped."""
        self.t0 = t0
        self.truth_t.clear()
        self.truth.clear()
        self.frame_t.clear()
        self.measured.clear()
        self.commands.clear()
        for values in self.estimates.values():
            values.clear()
        self.sim_time = self.truth_time = 0.0

    def tick(self) -> None:
        """Wall clock: the run's time now (``sim_time``), from the node's clock."""
        if self.wall_clock:
            self.sim_time = max(self.sim_time, self.node.get_clock().now().nanoseconds * 1e-9 - self.t0)

    def _on_clock(self, msg: Any) -> None:
        self.sim_time = max(self.sim_time, msg.clock.sec + msg.clock.nanosec * 1e-9)

    def _read(self, reader: Any, data: bytes) -> Any:
        """``reader(data)``, or None (counted in ``malformed``) when the bytes are no such message."""
        try:
            return reader(data)
        except cdr.CdrError:
            self.malformed += 1
            return None

    def _on_truth(self, data: bytes) -> None:
        msg = self._read(cdr.read_joint_state, data)
        if msg is None:
            return
        if self._index is None:
            try:
                self._index = tuple(
                    msg.name.index(n) for n in ('pan_camera', 'tilt_camera', 'pan_joint', 'tilt_joint')
                )
            except ValueError:
                self.malformed += 1
                return
        i = self._index
        if len(msg.position) <= max(i):
            self.malformed += 1
            return
        t = msg.sec + msg.nanosec * 1e-9 - self.t0
        self.truth_t.append(t)
        self.truth.append(tuple(msg.position[k] for k in i))
        self.truth_time = max(self.truth_time, t)

    def _on_angles(self, data: bytes) -> None:
        msg = self._read(cdr.read_vector3_stamped, data)
        if msg is None:
            return
        self.frame_t.append(msg.sec + msg.nanosec * 1e-9 - self.t0)
        self.measured.append((msg.x, msg.y))

    def _on_command(self, data: bytes) -> None:
        values = self._read(cdr.read_float64_multi_array, data)
        self.tick()
        if values is not None and len(values) == 2:
            self.commands.append((self.sim_time, values[0], values[1]))

    def _estimate(self, name: str) -> Any:
        def callback(data: bytes) -> None:
            values = self._read(cdr.read_float64_multi_array, data)
            self.tick()
            if values is not None and len(values) == 2:
                self.estimates[name].append((self.sim_time, values[0], values[1]))

        return callback

    def latest_error(self) -> np.ndarray:
        """The last few true pointing errors (rad)."""
        return np.asarray(self.truth[-50:], dtype=float)[:, :2] if self.truth else np.zeros((0, 2))

    def record(self, control_on_s: float, full_scale: np.ndarray, diverged: bool) -> Record:
        """The run as a metrics Record."""
        order = np.argsort(np.asarray(self.truth_t))
        t = np.asarray(self.truth_t)[order]
        truth = np.asarray(self.truth, dtype=float).reshape(-1, 4)[order]
        frames = np.argsort(np.asarray(self.frame_t))
        frame_t = np.asarray(self.frame_t)[frames]
        image = np.asarray(self.measured, dtype=float).reshape(-1, 2)[frames]
        found = np.all(np.isfinite(image), axis=1)
        measured = np.where(found[:, None], image * self.sign, np.nan)
        cmd = np.asarray(self.commands, dtype=float).reshape(-1, 3)
        on = cmd[:, 0] >= control_on_s
        saturated = (
            np.mean(np.abs(cmd[on, 1:]) >= full_scale * (1 - 1e-9), axis=0) if np.any(on) else np.zeros(2)
        )
        estimates = {}
        estimate_t = frame_t
        for name, values in self.estimates.items():
            arr = np.asarray(values, dtype=float).reshape(-1, 3)
            if arr.size:
                estimates[name] = arr[:, 1:]
                estimate_t = arr[:, 0]
        if estimates and len({v.shape[0] for v in estimates.values()}) > 1:
            n = min(v.shape[0] for v in estimates.values())
            estimates = {k: v[:n] for k, v in estimates.items()}
            estimate_t = estimate_t[:n]
        return Record(
            t=t,
            true_error=truth[:, :2],
            frame_t=frame_t,
            measured=measured,
            found=found,
            control_on_s=control_on_s,
            saturated_fraction=saturated,
            diverged=diverged,
            estimates=estimates,
            estimate_t=estimate_t if estimates else np.zeros(0),
            end_s=float(t[-1]) if t.size else 0.0,
            joint_angle=truth[:, 2:],
        )


# -- the run ----------------------------------------------------------------------------------------------


def _write_params(directory: Path, name: str, values: Mapping[str, Any]) -> Path:
    """``directory/<name>.yaml``, keyed by the node's name (so it also serves in a container)."""
    from pantilt_tools.launch.node import parameters_yaml

    path = directory / f'{name}.yaml'
    path.write_text(parameters_yaml(values, node=name), encoding='utf-8')
    return path


#: SCHED_FIFO priority of the node processes in graph runs, live and lock-step (``thread_priority``, as
#: ros2_control's default; docs/latency.md; the disturbance node's is ``rig_priority`` of it). Where it is
#: not permitted the nodes warn and run on.
GRAPH_THREAD_PRIORITY = 50


def graph_nodes(scenario: Scenario, directory: Path, log: str, live: bool = False,
                compose: bool = False, thread_priority: int | None = None) -> list[Any]:
    """The launch Nodes of the scenario, their parameter files written into ``directory``.

    Args:
        scenario: the scenario.
        directory: where the parameter files go.
        log: file the nodes' output is appended to.
        live: wall clock (no sim time, no lock-step) instead of the simulator owning time.
        compose: the tracker and the controller in one process (``vision_control_container``).
        thread_priority: SCHED_FIFO priority of the node processes (0: the default scheduler; None:
            ``GRAPH_THREAD_PRIORITY``, or 0 on the emulated Dynamixel rig, whose emulator alone runs
            real-time); the disturbance node's is ``rig_priority`` of it.

    With ``rig.backend: dynamixel-emulated``: the rig emulator and the hardware node's ``dynamixel`` backend
    on its bus (``directory/dynamixel-bus``) instead of the ``sim`` backend, always on the wall clock.
    """
    from pantilt_tools.launch.graph import (
        EMULATOR_PRIORITY,
        controller_node,
        disturbance_node,
        hardware_node,
        rig_emulator_node,
        rig_priority,
        tracker_node,
        vision_control_container,
    )

    output = f'file:{log}'
    if scenario.target:
        raise GraphRunError('target: a moving target runs in-process only (the graph renders a still '
                            'target; its score would be taken against bearing 0): run without --graph')
    hil = scenario.rig_backend == 'dynamixel-emulated'
    live = live or hil
    sim = not live
    if thread_priority is None:
        # HIL: the nodes on the default scheduler, the emulator alone real-time (EMULATOR_PRIORITY)
        thread_priority = 0 if hil else GRAPH_THREAD_PRIORITY
    if hil:
        from pantilt_tools.launch.paths import config_path

        link = directory / 'dynamixel-bus'
        # the settings of ros2_ws/launch/hil.py (ros2_ws/config/hil/), then the scenario's
        hw = hardware_node(quiet=True, thread_priority=thread_priority, backend='dynamixel',
                           extra_params=[config_path('hil/hardware')])
        hw = replace(hw, parameters=(*hw.parameters, _write_params(
            directory, 'hardware', dynamixel_hardware_parameters(scenario, link))))
        emulator = rig_emulator_node(link=link, baud=HIL_BAUD, ids=HIL_IDS, thread_priority=EMULATOR_PRIORITY,
                                     extra_params=[config_path('hil/rig_emulator')])
        emulator = replace(emulator, output=output, parameters=(*emulator.parameters, _write_params(
            directory, 'rig_emulator', rig_emulator_parameters(scenario))))
    else:
        hw = hardware_node(sim_time=sim, lockstep=sim, quiet=True, thread_priority=thread_priority)
        hw = replace(hw, parameters=(*hw.parameters, _write_params(directory, 'hardware',
                                                                   hardware_parameters(scenario))))
    tr = tracker_node(sim_time=sim, quiet=True, thread_priority=thread_priority)
    # the type is in the scenario's parameters file
    ct = controller_node(sim_time=sim, quiet=True, thread_priority=thread_priority)
    nodes = [
        replace(hw, output=output),
        replace(
            tr,
            parameters=(
                *tr.parameters,
                _write_params(directory, 'tracker', tracker_node_parameters(scenario)),
            ),
            output=output,
        ),
        replace(
            ct,
            parameters=(
                *ct.parameters,
                _write_params(directory, 'controller', controller_node_parameters(scenario)),
            ),
            output=output,
        ),
    ]
    if compose:
        nodes[1:3] = [vision_control_container(nodes[1], nodes[2])]
    if hil:
        nodes.insert(0, emulator)
    dist = disturbance_parameters(scenario, live=live)
    if dist is not None:
        dn = disturbance_node(sim_time=sim, quiet=True, thread_priority=rig_priority(thread_priority))
        nodes.append(
            replace(
                dn, parameters=(*dn.parameters, _write_params(directory, 'disturbance', dist)), output=output
            )
        )
    return nodes


def _tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(encoding='utf-8', errors='replace').splitlines()
    except OSError:
        return ''
    return '\n'.join(text[-lines:])


def _call(node: Any, executor: Any, client: Any, request: Any, timeout_s: float) -> Any:
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise GraphRunError(f'service {client.srv_name} not available after {timeout_s:g} s')
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    if not future.done():
        raise GraphRunError(f'service {client.srv_name}: no answer within {timeout_s:g} s')
    return future.result()


def _start_hardware(node: Any, executor: Any) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    client = node.create_client(ChangeState, '/hardware/change_state')
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        request = ChangeState.Request()
        request.transition.id = transition
        response = _call(node, executor, client, request, STARTUP_TIMEOUT_S)
        if not response.success:
            raise GraphRunError(f'hardware: lifecycle transition {transition} refused (see the node log)')


def _wait_for_nodes(node: Any, executor: Any, names: set[str], launch: Any, deadline: float) -> None:
    while True:
        present = {name for name, _ in node.get_node_names_and_namespaces()}
        if names <= present:
            return
        if launch.wait(0) is not None:
            raise GraphRunError(f'a node exited during start-up: {launch.reason}')
        if time.monotonic() > deadline:
            raise GraphRunError(
                f'start-up: nodes {sorted(names - present)} not discovered in {STARTUP_TIMEOUT_S:g} s'
            )
        executor.spin_once(timeout_sec=0.1)


def run_graph(
    scenario: Scenario,
    *,
    domain_id: int | None = None,
    bag_dir: str | Path | None = None,
    progress: TextIO | None = None,
    log_dir: str | Path | None = None,
    compose: bool = False,
    thread_priority: int | None = None,
    live: bool = False,
) -> RunResult:
    """Run ``scenario`` through the node graph (in lock-step; on the wall clock for an HIL rig) and score it.

    Args:
        scenario: what to run.
        domain_id: ROS_DOMAIN_ID of the run (default: the environment's, else a free one).
        bag_dir: record the run's topics (not the images) into this new rosbag2 (MCAP) directory.
        progress: stream for progress lines (None: quiet).
        log_dir: keep the nodes' output in ``log_dir/nodes.log`` (default: a temporary file, shown on
            failure).
        compose: the tracker and the controller in one process (docs/latency.md).
        thread_priority: SCHED_FIFO priority of the node processes (None: ``GRAPH_THREAD_PRIORITY``, or 0
            on the emulated Dynamixel rig, whose emulator alone runs real-time; 0: the default scheduler;
            ``docs/latency.md``; the disturbance node's is ``rig_priority`` of it).
        live: the ``sim`` backend on the wall clock (no sim time, no lock-step), as the live loop runs:
            the graph's own delays and jitter count, as on the emulated Dynamixel rig (always live).

    Raises:
        GraphRunError: the graph failed (the message carries the tail of the nodes' log).
    """
    import rclpy
    from pantilt_runtime.allocator import keep_large_buffers
    from pantilt_runtime.executor import LowLatencyExecutor
    from pantilt_runtime.realtime import sched_fifo_while
    from rclpy.signals import SignalHandlerOptions
    from std_srvs.srv import SetBool

    from pantilt_tools.launch import Launch, LaunchError, free_domain_id

    if domain_id is None:
        env = os.environ.get('ROS_DOMAIN_ID', '')
        domain_id = int(env) if env.isdigit() else free_domain_id()
    if bag_dir is not None and Path(bag_dir).exists():
        raise GraphRunError(f'--bag: {bag_dir} exists: refusing to overwrite')
    start_wall = time.perf_counter()
    total = scenario.phases.total_s
    control_on = scenario.phases.off_s
    with tempfile.TemporaryDirectory(prefix='pantilt-graph-') as tmp:
        tmp_path = Path(tmp)
        logs = Path(log_dir) if log_dir else tmp_path
        logs.mkdir(parents=True, exist_ok=True)
        log = logs / 'nodes.log'
        if thread_priority is None:
            thread_priority = 0 if scenario.rig_backend == 'dynamixel-emulated' else GRAPH_THREAD_PRIORITY
        hil = scenario.rig_backend == 'dynamixel-emulated'
        live = live or hil
        nodes = graph_nodes(scenario, tmp_path, str(log), live=live, compose=compose,
                            thread_priority=thread_priority)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        recorder = None
        bag = None
        diverged = False
        loop_start, loop_wall = start_wall, 0.0
        try:
            launch = Launch(nodes, domain_id=domain_id, stdout=io.StringIO(), handle_signals=False)
            with launch, contextlib.ExitStack() as scope:
                recorder = _Recorder(context, scenario.camera.image_sign, sim_time=not live)
                node = recorder.node
                keep_large_buffers()
                executor = LowLatencyExecutor(context=context)   # the recorder shares the 2 cores
                executor.add_node(node)
                moving = any(n.label == 'disturbance' for n in nodes)
                names = ({'hardware', 'tracker', 'controller'} | ({'disturbance'} if moving else set())
                         | ({'rig_emulator'} if hil else set()))
                _wait_for_nodes(node, executor, names, launch, time.monotonic() + STARTUP_TIMEOUT_S)
                # the nodes are up: this process records them at their priority, or it falls behind
                scope.enter_context(sched_fifo_while(thread_priority))
                enable = node.create_client(SetBool, '/controller/enable')
                if not enable.wait_for_service(timeout_sec=STARTUP_TIMEOUT_S):
                    raise GraphRunError('controller: ~/enable service not available')
                if bag_dir is not None:
                    from pantilt_tools.bags import BagRecorder

                    bag = BagRecorder(node, bag_dir, topics=list(BAG_TOPICS)).start()
                # let the subscriptions of every node match before time starts
                for _ in range(10):
                    executor.spin_once(timeout_sec=0.05)
                _start_hardware(node, executor)
                if live:    # the wall clock: time 0 of the record is now
                    recorder.start_at(node.get_clock().now().nanoseconds * 1e-9)
                loop_start = time.perf_counter()
                enable_future = None
                next_report = 10.0
                last_progress = (time.monotonic(), recorder.sim_time)
                next_divergence_check = 0.0
                while recorder.sim_time < total:
                    executor.spin_once(timeout_sec=0.05)
                    recorder.tick()
                    now = time.monotonic()
                    if launch.wait(0) is not None:
                        raise GraphRunError(f'a node exited: {launch.reason}')
                    if recorder.sim_time != last_progress[1]:
                        last_progress = (now, recorder.sim_time)
                    elif now - last_progress[0] > STALL_TIMEOUT_S:
                        raise GraphRunError(
                            f'sim time stalled at {recorder.sim_time:.2f} s for {STALL_TIMEOUT_S:g} s'
                        )
                    # Half a frame early: the switch lands (within a joint-state sample or two) before the
                    # frame delivered at off_s, the first the harness runs the law on.
                    early = 0.5 / scenario.camera.rate_hz
                    if enable_future is None and recorder.sim_time >= control_on - early:
                        enable_future = enable.call_async(SetBool.Request(data=True))
                    # judged 20 times a wall second, not on every message: on every one it was about 12 % of
                    # this process's time (cProfile), and this process shares the cores with the graph
                    if now >= next_divergence_check:
                        next_divergence_check = now + DIVERGENCE_CHECK_PERIOD_S
                        if is_diverged(recorder.latest_error(), DIVERGENCE_LIMIT_RAD):
                            diverged = True
                            break
                    if progress is not None and recorder.sim_time >= next_report:
                        wall = time.perf_counter() - start_wall
                        progress.write(
                            f'  sim {recorder.sim_time:6.1f} / {total:g} s   wall {wall:5.1f} s'
                            f'{"   control on" if enable_future is not None else ""}\n'
                        )
                        progress.flush()
                        next_report += 10.0
                if enable_future is not None and enable_future.done():
                    response = enable_future.result()
                    if response is not None and not response.success:
                        raise GraphRunError(f'controller refused ~/enable: {response.message}')
                loop_wall = time.perf_counter() - loop_start
                # drain what is in flight; the ground truth must reach the end of the run, or the scores
                # would be taken over a shorter window than the scenario's
                deadline = time.monotonic() + STALL_TIMEOUT_S
                while (not diverged and recorder.truth_time < total - RECORD_END_TOLERANCE_S
                       and time.monotonic() < deadline and launch.wait(0) is None):
                    executor.spin_once(timeout_sec=0.05)
                for _ in range(20):
                    executor.spin_once(timeout_sec=0.01)
                if not diverged and recorder.truth_time < total - RECORD_END_TOLERANCE_S:
                    raise GraphRunError(f'the recorder got the ground truth up to '
                                        f'{recorder.truth_time:.2f} s of the run\'s {total:g} s')
                if bag is not None:
                    bag.stop()
                    if bag.error is not None:   # e.g. the disk filled up: the bag lacks the end of the run
                        raise GraphRunError(f'--bag {bag_dir}: {bag.error}')
                    bag = None
        except (LaunchError, GraphRunError) as exc:
            tail = _tail(log)
            raise GraphRunError(f'{exc}' + (f'\n--- nodes log (tail) ---\n{tail}' if tail else '')) from None
        finally:
            if bag is not None:
                bag.stop()
            if recorder is not None:
                recorder.node.destroy_node()
            rclpy.try_shutdown(context=context)
    full_scale = np.asarray(scenario.rig.torque_full_scale, dtype=float)
    record = recorder.record(control_on, full_scale, diverged)
    score = score_record(scenario, record)
    result = RunResult(scenario, 'graph', score, record, time.perf_counter() - start_wall)
    result.diagnostics = dict(recorder.diagnostics)
    sim = record.end_s
    result.diagnostics['runner'] = {
        'startup_s': f'{loop_start - start_wall:.2f}',
        'loop_wall_s': f'{loop_wall:.2f}',
        'loop_real_time_factor': f'{sim / loop_wall:.2f}' if loop_wall > 0 else 'nan',
    }
    return result
