"""The pan/tilt hardware node: motor torque in, RVDT angles out, behind a lifecycle.

Lifecycle: *configure* builds the configuration from the parameters, opens the backend and starts
publishing state; *activate* enables the motors; *deactivate* writes zero torque, disables the motors and
keeps publishing state; *cleanup* closes the backend. The motors are never powered while inactive.
With ``autostart`` (default) the node configures and activates itself so that ``ros2 run`` just works. A
transition not valid from the current state is refused (``GuardedLifecycleNode``), never fatal.

The node reads the same for every backend: it declares its own parameters (``hardware_config``) and its
backend's (``drivers.load_backend``: the driver module's table), and hands the driver to a drive loop
(``drive_loop``), the one thread that owns it; the lifecycle callbacks switch that loop on and off, the
command subscription feeds it through the safety layer (``safety.py``, the same for every backend), and
``/diagnostics`` reports it with the driver's own ``diagnostics()``.

- Backend ``sim``: the simulated rig (``rig.py``: plant of eq. 1, camera, base motion from
  ``/stewart/base_motion``), stepped by the simulation thread (``sim_loop.py``), which owns time. With
  ``sim_time`` false it is paced by the wall clock and stamps are wall time; with ``sim_time`` true the
  node publishes ``/clock`` every ``clock_period_s`` of sim time and runs as fast as it can (or at
  ``real_time_factor``); with ``lockstep`` it waits for the controller's ``/control/processed`` acks and
  the base motion (``lockstep.py``). Commands apply from the sim instant at which they arrive.
- Any other backend (``dynamixel``: ``drivers/dynamixel.py``): a real device on the wall clock, cycled at
  ``joint_state_rate_hz`` by its owner thread (``device_loop.py``): read → ``/pantilt/joint_states`` →
  safety → write. A driver fault turns the torque off and is named on ``/diagnostics`` (ERROR); the node
  stays up, tries ``recover()`` about once a second and drives again only after a new activate. No
  camera, ``/clock`` or ground truth from this path (a camera node or the rig emulator publishes those).

Topics: subscribes ``/pantilt/effort_command`` (Float64MultiArray [pan, tilt], N·m) and, for ``sim``,
``/stewart/base_motion`` and ``/control/processed``; publishes ``/pantilt/joint_states``, ``/diagnostics``
and, for ``sim``, ``/camera/image_raw`` + ``/camera/camera_info`` (sensor-data QoS), ``/sim/ground_truth``,
``/clock`` (sim_time). SIGINT and SIGTERM stop it cleanly (zero torque, motors off, exit 0): :func:`main`.
"""

from __future__ import annotations

import array
import sys
import time
from collections.abc import Mapping
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pantilt_runtime.lifecycle import GuardedLifecycleNode
from pantilt_runtime.main import run_node
from pantilt_runtime.parameters import ParameterSpec, declare_parameters
from pantilt_runtime.realtime import declare_thread_priority
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

from pantilt_hw.device_loop import DeviceLoop
from pantilt_hw.drive_loop import DriveLoop, stamp_ns
from pantilt_hw.drivers import Backend, BackendError, DriverError, PanTiltDriver, ParameterRow, load_backend
from pantilt_hw.drivers.sim import SimConfig
from pantilt_hw.hardware_config import (
    LIVE_PARAMETERS,
    NODE_PARAMETERS,
    ConfigError,
    HardwareConfig,
    build_config,
    replace_live,
)
from pantilt_hw.hardware_topics import HardwarePublishers
from pantilt_hw.safety import SafetyLayer, WatchdogEvent
from pantilt_hw.sim_loop import SimulationLoop
from pantilt_runtime import cdr, trace

#: Python's GIL switch interval in this process, s (CPython's default is 0.005). The simulation thread waits
#: for lock-step acks that the executor thread receives: woken, it waits for the GIL until the executor
#: thread blocks or this interval ends. 0.5 ms cut the image ack wait from 9.8 to 6.7 ms and the joint-state
#: one from 1.27 to 1.09 ms (median, docs/latency.md).
GIL_SWITCH_INTERVAL_S = 0.0005


def _stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _stamp_ns(stamp: TimeMsg) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class HardwareNode(GuardedLifecycleNode):
    """The ``hardware`` lifecycle node (see the module docstring).

    Args:
        backend: the backend to run instead of the one the ``backend`` parameter names (tests: a fake
            driver); its ``name`` must be the parameter's value.
        kwargs: as ``rclpy.node.Node``'s.
    """

    def __init__(self, *, backend: Backend | None = None, **kwargs: Any) -> None:
        """Declare the parameters; nothing is opened before *configure*."""
        super().__init__('hardware', **kwargs)
        self.trace = trace.recorder(self.get_name())   # None unless PANTILT_TRACE_DIR is set
        declare_thread_priority(self)
        self._declare(NODE_PARAMETERS)
        self.backend: Backend | None = backend
        self.backend_error = ''
        if backend is None:
            try:
                self.backend = load_backend(self.get_parameter('backend').value)
            except BackendError as exc:
                self.backend_error = str(exc)
        self._table = NODE_PARAMETERS + (self.backend.parameters if self.backend is not None else ())
        if self.backend is not None:
            self._declare(self.backend.parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.config: HardwareConfig | None = None
        self.safety: SafetyLayer | None = None
        self.loop: DriveLoop | None = None
        self._outputs: HardwarePublishers | None = None
        self._entities: list[Any] = []
        self.configure_error = ''
        self.activate_error = ''
        #: Messages dropped as bytes that are no message of their topic's type, by subscription.
        self.undecodable = {'commands': 0, 'acks': 0}

    def _declare(self, table: tuple[ParameterRow, ...]) -> None:
        declare_parameters(self, [ParameterSpec(*row) for row in table])

    @property
    def active(self) -> bool:
        """True while the motors are driven (active and not faulted)."""
        return self.loop is not None and self.loop.active

    @property
    def driver(self) -> PanTiltDriver | None:
        """The backend's driver while configured."""
        return self.loop.driver if self.loop is not None else None

    # -- parameters ---------------------------------------------------------------------------------
    def parameter_values(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Current parameter values (None = unset; arrays as lists), with ``overrides`` applied."""
        values: dict[str, Any] = {}
        for name, *_ in self._table:
            try:
                p = self.get_parameter(name)
            except ParameterUninitializedException:
                values[name] = None
                continue
            values[name] = None if p.type_ is Parameter.Type.NOT_SET else p.value
        values.update(overrides or {})
        for name, default, *_ in self._table:
            value = values[name]
            if isinstance(value, list | tuple | array.array):
                double = default is Parameter.Type.DOUBLE_ARRAY or (
                    isinstance(default, list) and default and isinstance(default[0], float))
                values[name] = [float(x) for x in value] if double else list(value)
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if self.backend is None:
            return SetParametersResult(successful=False, reason=self.backend_error)
        overrides = {p.name: (None if p.type_ is Parameter.Type.NOT_SET else p.value) for p in params}
        try:
            config = build_config(self.parameter_values(overrides), self.backend)
        except (ConfigError, KeyError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        live = LIVE_PARAMETERS | self.backend.live_parameters
        if self.config is not None and any(p.name in live for p in params):
            self.config = replace_live(self.config, config, self.backend)
            if self.loop is not None:
                self.loop.apply_live(self.config.limits, self.config.driver)
                self._diagnostics_timer.timer_period_ns = round(self.config.diagnostics_period_s * 1e9)
        return SetParametersResult(successful=True)

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the configuration, open the backend, start publishing state."""
        try:
            if self.backend is None:
                raise ConfigError(self.backend_error)
            config = build_config(self.parameter_values(), self.backend)
        except ConfigError as exc:
            self.get_logger().error(f'configure failed: {exc}')
            self.configure_error = str(exc)
            return TransitionCallbackReturn.FAILURE
        try:
            driver = self.backend.build_driver(config.driver, config.limits, time.time)
        except (BackendError, DriverError) as exc:
            self.get_logger().error(f'configure failed: {exc}')
            self.configure_error = str(exc)
            return TransitionCallbackReturn.FAILURE
        self.config = config
        self.safety = SafetyLayer(config.limits)
        self._create_entities(config)
        self.loop = self._make_loop(config, driver, self.safety, self._outputs)
        try:
            self.loop.start()
        except DriverError as exc:
            self.get_logger().error(f'configure failed: backend {config.backend}: {exc}')
            self.configure_error = str(exc)
            self.loop = None
            self._destroy_entities()
            self.config = None
            return TransitionCallbackReturn.FAILURE
        self.configure_error = ''
        sim = config.driver if isinstance(config.driver, SimConfig) else None
        self.get_logger().info(
            f"configured: backend {config.backend}, "
            f"{'sim time' if sim is not None and sim.sim_time else 'wall clock'}"
            + (', lock-step' if sim is not None and sim.lockstep else ''))
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the motors (zero torque until a fresh command)."""
        try:
            self.loop.enable()
        except DriverError as exc:
            self.get_logger().error(f'activate failed: {exc}')
            self.activate_error = str(exc)
            return TransitionCallbackReturn.FAILURE
        self.activate_error = ''
        self.get_logger().info('active: motors enabled')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero torque and disable the motors; state keeps being published."""
        if self.loop is not None:
            self.loop.disable()
        self.get_logger().info('inactive: motors disabled')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the drive loop and close the backend."""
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

    def _make_loop(self, config: HardwareConfig, driver: PanTiltDriver, safety: SafetyLayer,
                   outputs: HardwarePublishers) -> DriveLoop:
        if not isinstance(config.driver, SimConfig):
            return DeviceLoop(driver, safety, config.joint_state_rate_hz, outputs, self.get_logger(),
                              clock=time.time, running=self.context.ok, torque_dither=config.torque_dither,
                              torque_dither_hold_s=config.torque_dither_hold_s)
        sim = config.driver
        epoch_s = 0.0 if sim.sim_time else self.get_clock().now().nanoseconds * 1e-9
        return SimulationLoop(driver, safety, sim, outputs, self.get_logger(), epoch_s=epoch_s,
                              running=self.context.ok, torque_dither=config.torque_dither,
                              torque_dither_hold_s=config.torque_dither_hold_s)

    def _teardown(self) -> None:
        if self.loop is not None:
            self.loop.stop()
        self._destroy_entities()
        self.loop = None
        self.config = None

    def destroy_node(self) -> None:
        """Stop the drive loop's thread before the node goes."""
        self._teardown()
        super().destroy_node()

    # -- ROS entities -------------------------------------------------------------------------------
    def _create_entities(self, config: HardwareConfig) -> None:
        self._outputs = HardwarePublishers(self, config)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # The command subscription is created before the ack's: a single-threaded executor takes ready
        # subscriptions in creation order, so a command published before its ack is applied first.
        # raw, so that bytes which are no such message are counted here (typed, the middleware drops them
        # unseen, printing only a Fast CDR error)
        self._entities = [self.create_subscription(Float64MultiArray, '/pantilt/effort_command',
                                                   self._on_command, reliable, raw=True)]
        if isinstance(config.driver, SimConfig):
            self._entities += [
                self.create_subscription(MultiDOFJointTrajectory, '/stewart/base_motion',
                                         self._on_base_motion, reliable, raw=True),
                # deep: a burst of acks (each joint-state sample's) must not push an image's out of the queue
                self.create_subscription(Header, '/control/processed', self._on_processed,
                                         QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
                                         raw=True),
            ]
        self._diagnostics_timer = self.create_timer(config.diagnostics_period_s, self._publish_diagnostics,
                                                    clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._entities.append(self._diagnostics_timer)

    def _destroy_entities(self) -> None:
        for entity in self._entities:
            if hasattr(entity, 'cancel'):
                entity.cancel()
                self.destroy_timer(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        if self._outputs is not None:
            self._outputs.destroy()
            self._outputs = None

    # -- callbacks (executor thread) ----------------------------------------------------------------
    def _decode(self, data: bytes, msgtype: type, kind: str) -> Any:
        """``data`` as a ``msgtype`` message, or None when it is none (counted in ``undecodable[kind]``)."""
        try:
            return deserialize_message(data, msgtype)
        except _rclpy.RMWError as exc:
            self._undecodable(kind, msgtype.__name__, exc)
            return None

    def _undecodable(self, kind: str, type_name: str, exc: Exception) -> None:
        self.undecodable[kind] += 1
        self.get_logger().warning(f'{kind}: bytes that are no {type_name} dropped ({exc})',
                                  throttle_duration_sec=1.0)

    def _on_command(self, data: bytes) -> None:
        loop = self.loop
        if loop is None:
            return
        try:   # the CDR reader: a fraction of rclpy's deserialisation, on the command → write path
            values = cdr.read_float64_multi_array(data)
        except cdr.CdrError as exc:
            self._undecodable('commands', Float64MultiArray.__name__, exc)
            return
        check, event = loop.submit(values)
        if check is not None and not check.accepted:
            self.get_logger().warning(f'command dropped: {check.reason}', throttle_duration_sec=1.0)
        if event is WatchdogEvent.RECOVERED:
            self.get_logger().info('watchdog: fresh commands, torque restored')

    def _on_base_motion(self, data: bytes) -> None:
        """One serialised trajectory (raw: building 51 points of rclpy messages held the GIL for ms)."""
        loop = self.loop
        if not isinstance(loop, SimulationLoop):
            return
        reason = loop.take_base_motion(data)
        if reason is not None:
            self.get_logger().warning(f'base motion dropped: {reason}', throttle_duration_sec=1.0)

    def _on_processed(self, data: bytes) -> None:
        loop = self.loop
        if isinstance(loop, SimulationLoop):
            msg = self._decode(data, Header, 'acks')
            if msg is not None:
                loop.take_ack(msg.frame_id, _stamp_ns(msg.stamp))

    # -- diagnostics --------------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        cfg, loop, safety = self.config, self.loop, self.safety
        if cfg is None or loop is None or self._outputs is None:
            return
        with loop.lock:
            tripped = safety.watchdog.tripped
            values: dict[str, Any] = {
                'active': loop.active, 'watchdog_tripped': tripped,
                'watchdog_trips': safety.watchdog.trips, 'commands_accepted': safety.counters.accepted,
                'commands_dropped': safety.counters.dropped_total, 'torque_clipped': safety.counters.clipped,
                'travel_limited': safety.counters.travel_limited,
                'commands_undecodable': self.undecodable['commands'],
                'acks_undecodable': self.undecodable['acks']}
            for reason, n in safety.counters.dropped.items():
                values[f'commands_dropped_{reason}'] = n
            t = loop.now()
        values.update(loop.diagnostics())
        values.update(loop.driver.diagnostics())
        fault = loop.fault
        warning = loop.warning()
        status = DiagnosticStatus(name=f'{self.get_name()}: {cfg.backend}',
                                  hardware_id=f'pantilt_{cfg.backend}')
        if fault:
            status.level, status.message = DiagnosticStatus.ERROR, fault
        elif tripped:
            status.level, status.message = DiagnosticStatus.WARN, 'watchdog tripped: torque zero'
        elif warning:
            status.level, status.message = DiagnosticStatus.WARN, warning
        else:
            status.level, status.message = DiagnosticStatus.OK, 'active' if loop.active else 'inactive'
        status.values = [KeyValue(key=k, value=str(val)) for k, val in values.items()]
        array_msg = DiagnosticArray(status=[status])
        array_msg.header.stamp = _stamp(stamp_ns(loop.epoch_s, t))
        self._outputs.diagnostics.publish(array_msg)


def start(node: HardwareNode) -> str:
    """Configure and activate ``node`` through its own transitions; the failure reason or ''."""
    node.trigger_configure()
    if node.config is None:
        return getattr(node, 'configure_error', '') or 'configure failed'
    node.trigger_activate()
    if not node.active:
        return f"activate failed: {getattr(node, 'activate_error', '')}".rstrip(': ')
    return ''


def _build() -> HardwareNode:
    """The node, started when ``autostart`` (a failure raises ``ConfigError`` with the reason)."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    node = HardwareNode()
    if node.get_parameter('autostart').value:
        reason = start(node)
        if reason:
            node.destroy_node()
            raise ConfigError(reason)
    return node


def main(args: list[str] | None = None) -> int:
    """Run the hardware node (``ros2 run pantilt_hw hardware``); the exit code.

    Through ``pantilt_runtime.main.run_node`` with ``own_signals``: SIGINT and SIGTERM only raise a flag
    (rclpy's handler would shut the context down at once, under the drive loop's feet: ``Failed to publish:
    publisher's context is invalid``); the spin sees it within 0.1 s, then the drive loop is stopped (zero
    torque, motors off, device closed) and joined, the entities destroyed, and only then the context shut
    down: a clean stop, exit 0, whenever the signal lands (also during start-up). A failure to start (a
    parameter, the device) is one line and exit 1.
    """
    return run_node(_build, args, name='hardware', what='cannot start', own_signals=True)


if __name__ == '__main__':
    sys.exit(main())
