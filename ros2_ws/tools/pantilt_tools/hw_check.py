"""``pantilt hw check``: a configured ``hardware`` node's settings against its servos' registers.

The settings come from ROS 2 params files (:func:`load_params_files`) or from the running node's parameter
services (:func:`node_parameters`); :func:`check` opens the bus at ``dynamixel.baud_rate``, pings and reads
each configured servo and compares it with what the ``dynamixel`` backend writes at configure — the wanted
values come from the backend itself (``dynamixel_config.servo_setup`` and the driver's Drive Mode rule) —
and reports the port's USB latency timer. Nothing is written. The command line is :mod:`pantilt_tools.hw`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pantilt_hw.drivers.dynamixel import DRIVE_MODE_CLEARED
from pantilt_hw.drivers.dynamixel_bus import latency_timer_path, read_latency_timer_s
from pantilt_hw.drivers.dynamixel_config import DynamixelConfig, DynamixelConfigError, servo_setup
from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.safety import JOINT_NAMES, SafetyError, SafetyLimits
from pantilt_tools.hw import HwError, ServoReport, mode_name, open_bus
from pantilt_tools.launch.params_files import node_entries, node_keys

#: ``dynamixel.torque_constant_nm_per_a`` this far from the model's datasheet figure is worth a warning.
KT_TOLERANCE = 0.25
#: A torque limit that limits nothing (``safety.torque_limit`` unset), N·m.
UNLIMITED_NM = 1e9
#: Params-file entries that apply to the hardware node (ROS 2's wildcard and its name).
NODE_KEYS = node_keys('hardware')


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (a YAML error's problem and where, not its excerpt)."""
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None)
    if problem and mark is not None:
        return f'not YAML: {problem} (line {mark.line + 1}, column {mark.column + 1})'
    return ' '.join(str(exc).split())


@dataclass(frozen=True)
class Finding:
    """One line of ``check``'s report: ``ok``, ``warn`` or ``mismatch``."""

    level: str
    text: str


def load_params_files(paths: Sequence[Path]) -> dict[str, Any]:
    """The hardware node's parameters in ROS 2 params files (entries ``/**`` and ``hardware``), in order.

    Raises:
        HwError: a file cannot be read or holds no such entry (code 2).
    """
    values: dict[str, Any] = {}
    for path in paths:
        try:
            document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError) as exc:
            raise HwError(f'--params-file {path}: {one_line(exc)}', code=2) from None
        if not isinstance(document, Mapping):
            raise HwError(f'--params-file {path}: a ROS 2 params file expected (node: ros__parameters: …)',
                          code=2)
        entries = node_entries(document, 'hardware')
        if not entries:
            raise HwError(f'--params-file {path}: no entry for the hardware node ({", ".join(NODE_KEYS)})',
                          code=2)
        for params in entries:
            values.update(params)
    return values


def node_parameters(node_name: str, timeout_s: float) -> dict[str, Any]:
    """The ``dynamixel.*``, ``safety.*`` and ``rig.*`` parameters of a running node.

    Raises:
        HwError: the node's parameter services do not answer within ``timeout_s``.
    """
    import rclpy
    import rclpy.executors
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('pantilt_hw_check', context=context, start_parameter_services=False)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            client = AsyncParameterClient(node, node_name)
            if not client.wait_for_services(timeout_sec=timeout_s):
                raise HwError(f'node {node_name} does not answer (no parameter services within '
                              f'{timeout_s:g} s): is it running, in this ROS_DOMAIN_ID?')

            def result(future: Any, what: str) -> Any:
                executor.spin_until_future_complete(future, timeout_sec=timeout_s)
                if not future.done() or future.result() is None:
                    raise HwError(f'node {node_name}: no answer to {what} within {timeout_s:g} s')
                return future.result()

            listed = result(client.list_parameters(['dynamixel', 'safety', 'rig'], 0), 'list_parameters')
            names = list(listed.result.names)
            if not names:
                return {}
            got = result(client.get_parameters(names), 'get_parameters')
            return {name: parameter_value_to_python(value) for name, value in zip(names, got.values)}
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _safety_limits(values: Mapping[str, Any]) -> tuple[SafetyLimits, bool]:
    """The safety limits the node would run with, and whether ``safety.torque_limit`` was set."""
    defaults = SafetyLimits(torque_limit=(UNLIMITED_NM, UNLIMITED_NM))
    torque = values.get('safety.torque_limit') or None
    try:
        limits = SafetyLimits(
            torque_limit=tuple(torque) if torque else defaults.torque_limit,
            position_min=tuple(values.get('safety.position_min') or defaults.position_min),
            position_max=tuple(values.get('safety.position_max') or defaults.position_max))
    except SafetyError as exc:
        raise HwError(f'safety.{exc}') from None
    return limits, torque is not None


def check_servo(config: DynamixelConfig, limits: SafetyLimits, joint: int, report: ServoReport,
                port: str | None = None) -> list[Finding]:
    """What differs between one servo's registers and what the backend writes at configure.

    ``port`` names the device in the advice a finding gives (default ``config.port``).

    The wanted values are the backend's own (``dynamixel_config.servo_setup``, the driver's Drive Mode
    rule), so ``check`` and the driver cannot disagree about them.
    """
    findings: list[Finding] = []

    def mismatch(text: str) -> None:
        findings.append(Finding('mismatch', text))

    model = report.model
    if model is None:
        mismatch(f'model number {report.model_number} is no model the driver knows')
        return findings
    if config.model != 'auto' and model.name != config.model:
        mismatch(f'model {model.name}, but dynamixel.model is {config.model}')
    if config.torque_constant_nm_per_a is not None:
        kt = config.torque_constant_nm_per_a[joint]
        ratio = kt / model.torque_constant_nm_per_a
        if abs(ratio - 1.0) > KT_TOLERANCE:
            findings.append(Finding(
                'warn', f'dynamixel.torque_constant_nm_per_a {kt:g} N·m/A is {ratio:.2f} × the '
                        f'{model.name}\'s {model.torque_constant_nm_per_a:.4g}: chosen for another model?'))
    if report.operating_mode != ct.OperatingMode.CURRENT:
        mismatch(f'operating mode {mode_name(report.operating_mode)}, the backend runs 0 (current)')
    if report.drive_mode & DRIVE_MODE_CLEARED:
        mismatch(f'drive mode {report.drive_mode:#04x}: the backend clears bits 0 (reverse) and 3 (torque on '
                 'by goal update)')
    if report.return_delay_lsb != config.return_delay_lsb:
        mismatch(f'return delay {report.return_delay_lsb * 2} us, dynamixel.return_delay_us is '
                 f'{config.return_delay_us}')
    try:
        setup = servo_setup(config, limits, joint, report.id, model, report.firmware)
    except DynamixelConfigError as exc:
        mismatch(f'{exc}: the driver refuses to configure')
        setup = None
    if setup is not None:
        wanted = setup.current_limit_lsb
        if report.current_limit_lsb != wanted:
            mismatch(f'current limit {report.current_limit_lsb} LSB '
                     f'({report.current_limit_lsb * model.current_lsb_a:.3f} A), the backend writes {wanted} '
                     f'({wanted * model.current_lsb_a:.3f} A)')
        low, high = setup.position_limits
        if (report.min_position_limit, report.max_position_limit) != (low, high):
            mismatch(f'position limits {report.min_position_limit}..{report.max_position_limit}, the backend '
                     f'writes {low}..{high} (safety.position_min/max, direction, zero offset)')
    if report.hardware_error:
        mismatch(f'hardware error latched: {ct.describe_hardware_error(report.hardware_error)} (only a '
                 f'reboot clears it: pantilt hw scan --port {port or config.port} --reboot {report.id})')
    if report.bus_watchdog < 0:
        findings.append(Finding('warn', 'bus watchdog tripped (the backend clears it at activate)'))
    if report.torque_enable:
        findings.append(Finding('warn', 'torque is on (a hardware node is driving it)'))
    return findings


def latency_finding(port: str) -> Finding:
    """The USB latency timer behind ``port``: ok at ≤ 1 ms, a warning above, or 'not a USB serial device'."""
    latency = read_latency_timer_s(port)
    if latency is None:
        return Finding('ok', f'latency timer: not a USB serial device ({port})')
    text = f'latency timer {latency * 1e3:g} ms ({latency_timer_path(port)})'
    if latency > 1e-3:
        return Finding('warn', f'{text}: above 1 ms, every reply waits for it; set it to 1 (udev rule in '
                               'docs/hardware.md)')
    return Finding('ok', text)


def check(values: Mapping[str, Any], port: str | None = None) -> tuple[list[str], int]:
    """Compare a node's settings with its servos' registers.

    Args:
        values: the node's parameters (dotted names).
        port: a device path to use instead of ``dynamixel.port``.

    Returns:
        The report's lines and the number of mismatches.

    Raises:
        HwError: the settings are refused, or the port cannot be opened.
    """
    if not any(name.startswith('dynamixel.') for name in values):
        raise HwError('no dynamixel.* parameters (is the node running backend dynamixel?)')
    try:
        config = DynamixelConfig.from_parameters(values)
    except DynamixelConfigError as exc:
        raise HwError(str(exc)) from None
    limits, torque_set = _safety_limits(values)
    device = port or config.port
    lines = [f'{device} at {config.baud_rate} bit/s, servos {config.ids[0]} (pan) and {config.ids[1]} (tilt)']
    findings = [latency_finding(device)]
    if not torque_set:
        findings.append(Finding('ok', 'safety.torque_limit unset: the current limit is checked against '
                                      'dynamixel.current_limit_a (or the model maximum) alone'))
    lines += [f'  {f.level}: {f.text}' for f in findings]
    mismatches = 0
    with open_bus(device, config.baud_rate) as session:
        for joint, servo_id in enumerate(config.ids):
            name = JOINT_NAMES[joint]
            if session.ping(servo_id) is None:
                lines.append(f'{name} (ID {servo_id}): mismatch: no answer on {device} at {config.baud_rate} '
                             'bit/s (pantilt hw scan finds it at any rate)')
                mismatches += 1
                continue
            report = session.read_report(servo_id)
            found = check_servo(config, limits, joint, report, port=device)
            mismatches += sum(f.level == 'mismatch' for f in found)
            head = f'{name} (ID {servo_id}) {report.model_name} firmware {report.firmware}'
            if not any(f.level == 'mismatch' for f in found):
                head += ': ok'
            lines.append(head)
            lines += [f'  {f.level}: {f.text}' for f in found]
    lines.append('check: ' + (f'{mismatches} mismatch{"es" if mismatches != 1 else ""}' if mismatches else
                              'the servos match the settings'))
    return lines, mismatches
