"""``pantilt hw scan`` and ``pantilt hw check`` against emulated XM430-W350 servos on a pty.

Every test that talks to a bus also reads the emulator's packet log: scan and check send pings and reads
only, unless a flag asks for a write (then exactly that write, to that servo).
"""

from __future__ import annotations

import dataclasses
import threading

import pytest
import rclpy
import rclpy.executors

from pantilt_hw.drivers.dynamixel import DynamixelDriver
from pantilt_hw.drivers.dynamixel_config import DynamixelConfig
from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.dynamixel.control_table import HardwareError
from pantilt_hw.dynamixel.protocol import Instruction
from pantilt_hw.emulator import EmulatedBus, EmulatedServo
from pantilt_hw.safety import SafetyLimits
from pantilt_tools import cli, hw, hw_check
from pantilt_tools.hw import ServoReport
from pantilt_tools.hw_check import check_servo, latency_finding, load_params_files
from pantilt_tools.launch.environment import free_domain_id
from pantilt_tools.launch.params_files import flatten

READS = {Instruction.PING, Instruction.READ}
ONE_MBIT = '1000000'


@pytest.fixture
def bus():
    """Two XM430-W350, IDs 1 and 2, at 1 Mbit/s, factory settings otherwise."""
    with EmulatedBus([EmulatedServo(1), EmulatedServo(2)]) as emulated:
        yield emulated


def instructions(bus: EmulatedBus) -> list[tuple[int, int]]:
    return [(entry.packet.id, entry.packet.instruction) for entry in bus.packet_log]


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(['hw', *argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in err, err
    return lines[0]


def put(servo: EmulatedServo, field: ct.Field, value: int) -> None:
    assert servo.write(field.address, ct.to_unsigned(value, field.size).to_bytes(field.size, 'little')) == 0


# -- scan ---------------------------------------------------------------------------------------------------


def test_scan_lists_both_servos_and_writes_nothing(bus, capsys):
    code, out, err = run(capsys, 'scan', '--port', bus.port_name, '--baud', ONE_MBIT)
    assert code == 0 and err == ''
    assert f'{bus.port_name} at 1000000 bit/s: 2 servos' in out
    rows = [line.split() for line in out.splitlines() if line[:1].isdigit()]
    assert [row[:3] for row in rows] == [['1', 'XM430-W350', '48'], ['2', 'XM430-W350', '48']]
    for column in ('ID', 'model', 'firmware', 'mode', 'current limit', 'position limits', 'return delay',
                   'bus watchdog', 'hardware error', 'voltage', 'temperature', 'position', 'torque'):
        assert column in out
    assert '3 (position)' in out and '1193 (3.209 A)' in out and '0..4095' in out and '500 us' in out
    assert '12.0 V' in out and '40 C' in out
    assert {inst for _, inst in instructions(bus)} <= READS


def test_scan_tries_each_rate_and_reports_each_servo_at_its_own():
    servos = [EmulatedServo(1, baud_code=3), EmulatedServo(7, baud_code=1)]     # 1 Mbit/s, 57600
    with EmulatedBus(servos) as bus:
        reports = hw.scan(bus.port_name, [1_000_000, 57_600])
        assert [(r.id, r.baud_rate) for r in reports] == [(1, 1_000_000), (7, 57_600)]
        assert {inst for _, inst in instructions(bus)} <= READS


def test_scan_default_rates_start_at_the_backends_rate():
    assert hw.SCAN_RATES[:2] == (1_000_000, 57_600)
    assert sorted(hw.SCAN_RATES) == sorted(ct.BAUD_RATE_CODES.values())


@pytest.mark.parametrize(
    ('argv', 'code', 'message'),
    [
        (['--baud', '115200'], 1, 'no servo found on'),
        (['--baud', ONE_MBIT, '--reboot', '9'], 2, '--reboot: no servo 9 found'),
        (['--baud', ONE_MBIT, '--set-id', '1:2'], 2, '--set-id: ID 2 is taken'),
    ],
)
def test_scan_refusals_are_one_line_and_write_nothing(bus, capsys, argv, code, message):
    got, _, err = run(capsys, 'scan', '--port', bus.port_name, *argv)
    assert got == code
    assert message in one_line_error(err)
    assert {inst for _, inst in instructions(bus)} <= READS


@pytest.mark.parametrize(
    ('argv', 'message'),
    [
        (['--set-id', '1'], '--set-id: A:B expected'),
        (['--set-id', '1:300'], '--set-id: the new ID must be 0 … 252'),
        (['--set-baud', '1:12345'], '--set-baud: one of'),
        (['--baud', '12345'], '--baud: 12345 is not an X-series rate'),
        (['--baud', 'fast'], '--baud: bit/s rates separated by commas expected'),
    ],
)
def test_wrong_arguments_are_refused_before_the_bus_is_opened(bus, capsys, argv, message):
    got, _, err = run(capsys, 'scan', '--port', bus.port_name, *argv)
    assert got == 2 and message in one_line_error(err)
    assert len(bus.packet_log) == 0


def test_scan_without_a_port_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, 'scan', '--port', str(tmp_path / 'ttyUSB9'), '--baud', ONE_MBIT)
    assert code == 2
    assert one_line_error(err).startswith(f'pantilt hw scan: cannot open {tmp_path / "ttyUSB9"}: ')


def test_reboot_clears_a_latched_hardware_error_and_sends_only_the_reboot(bus, capsys):
    bus.raise_hardware_error(2, HardwareError.OVERLOAD)
    code, out, err = run(capsys, 'scan', '--port', bus.port_name, '--baud', ONE_MBIT, '--reboot', '2')
    assert code == 0, err
    before, after = out.split('rebooted servo 2 at 1000000 bit/s')
    assert 'overload' in before and 'overload' not in after and after.count('XM430-W350') == 2
    writes = [(i, inst) for i, inst in instructions(bus) if inst not in READS]
    assert writes == [(2, Instruction.REBOOT)]
    assert bus.servos[2].hardware_error == 0


def test_set_id_writes_the_id_of_that_servo_only(bus, capsys):
    code, out, err = run(capsys, 'scan', '--port', bus.port_name, '--baud', ONE_MBIT, '--set-id', '2:5')
    assert code == 0 and 'servo 2 is now ID 5' in out, err
    assert sorted(bus.servos) == [1, 5]
    writes = [entry.packet for entry in bus.packet_log if entry.packet.instruction not in READS]
    assert [(p.id, p.instruction, p.params) for p in writes] == [(2, Instruction.WRITE, b'\x07\x00\x05')]
    table = out.split('servo 2 is now ID 5')[1]
    assert [line.split()[0] for line in table.splitlines() if line[:1].isdigit()] == ['1', '5']


def test_set_baud_moves_that_servo_to_the_new_rate(bus, capsys):
    code, out, err = run(capsys, 'scan', '--port', bus.port_name, '--baud', ONE_MBIT, '--set-baud', '1:57600')
    assert code == 0 and 'servo 1 now talks at 57600 bit/s' in out, err
    assert bus.servos[1].baud_rate == 57_600 and bus.servos[2].baud_rate == 1_000_000
    after = out.split('now talks at 57600 bit/s')[1]
    assert f'{bus.port_name} at 57600 bit/s: 1 servo' in after
    writes = [entry.packet for entry in bus.packet_log if entry.packet.instruction not in READS]
    assert [(p.id, p.params) for p in writes] == [(1, b'\x08\x00\x01')]


def test_eeprom_writes_are_refused_while_torque_is_on(bus, capsys):
    put(bus.servos[2], ct.TORQUE_ENABLE, 1)
    bus.packet_log.clear()
    code, _, err = run(capsys, 'scan', '--port', bus.port_name, '--baud', ONE_MBIT, '--set-id', '2:5')
    assert code == 1 and 'servo 2 has torque on' in one_line_error(err)
    assert {inst for _, inst in instructions(bus)} <= READS and sorted(bus.servos) == [1, 2]


# -- check: the comparison, table-driven ------------------------------------------------------------------

CONFIG = DynamixelConfig(port='/dev/ttyDXL', zero_offset_rad=(3.0, 3.2), direction=(1, -1))
LIMITS = SafetyLimits(torque_limit=(1.0, 0.5))
#: What the backend writes for the pan servo with CONFIG and LIMITS (1.0 N·m / 1.783 N·m/A / 2.69 mA).
CONFIGURED = ServoReport(
    id=1, baud_rate=1_000_000, model_number=1020, firmware=48, drive_mode=0, operating_mode=0,
    current_limit_lsb=208, max_position_limit=2346, min_position_limit=1565, return_delay_lsb=0,
    torque_enable=0, hardware_error=0, bus_watchdog=0, present_position=1955, input_voltage_dv=120,
    temperature_c=40)


def test_the_reference_report_is_what_the_backend_writes():
    assert check_servo(CONFIG, LIMITS, 0, CONFIGURED) == []


@pytest.mark.parametrize(
    ('changes', 'config', 'level', 'text'),
    [
        ({'operating_mode': 3}, {}, 'mismatch', 'operating mode 3 (position), the backend runs 0'),
        ({'drive_mode': 0x01}, {}, 'mismatch', 'drive mode 0x01'),
        ({'drive_mode': 0x08}, {}, 'mismatch', 'drive mode 0x08'),
        ({'drive_mode': 0x04}, {}, None, None),                         # bit 2 (profile) is the user's
        ({'return_delay_lsb': 250}, {}, 'mismatch', 'return delay 500 us, dynamixel.return_delay_us is 0'),
        ({'current_limit_lsb': 1193}, {}, 'mismatch',
         'current limit 1193 LSB (3.209 A), the backend writes 208'),
        ({'current_limit_lsb': 111}, {'current_limit_a': (0.3, 0.3)}, None, None),     # 0.3 A / 2.69 mA
        ({}, {'current_limit_a': (5.0, 5.0)}, 'mismatch', 'exceeds the XM430-W350'),
        ({'max_position_limit': 4095, 'min_position_limit': 0}, {}, 'mismatch',
         'position limits 0..4095, the backend writes 1565..2346'),
        ({'hardware_error': 0x24}, {}, 'mismatch', 'hardware error latched: overload, overheating'),
        ({'bus_watchdog': -1}, {}, 'warn', 'bus watchdog tripped'),
        ({'torque_enable': 1}, {}, 'warn', 'torque is on'),
        ({}, {'model': 'XH430-W350'}, 'mismatch', 'model XM430-W350, but dynamixel.model is XH430-W350'),
        ({'current_limit_lsb': 371}, {'torque_constant_nm_per_a': (1.0, 1.0)}, 'warn',
         'chosen for another model?'),
        ({'current_limit_lsb': 232}, {'torque_constant_nm_per_a': (1.6, 1.6)}, None, None),   # within 25 %
        ({'model_number': 4242}, {}, 'mismatch', 'model number 4242 is no model the driver knows'),
    ],
)
def test_check_servo_findings(changes, config, level, text):
    report = dataclasses.replace(CONFIGURED, **changes)
    found = check_servo(dataclasses.replace(CONFIG, **config), LIMITS, 0, report)
    if level is None:
        assert found == []
    else:
        assert [(f.level, text in f.text) for f in found] == [(level, True)], found


@pytest.mark.parametrize(
    ('latency_s', 'level', 'text'),
    [(None, 'ok', 'not a USB serial device'), (0.001, 'ok', 'latency timer 1 ms'),
     (0.016, 'warn', 'latency timer 16 ms'), (0.002, 'warn', 'above 1 ms')],
)
def test_latency_timer_finding(monkeypatch, latency_s, level, text):
    monkeypatch.setattr(hw_check, 'read_latency_timer_s', lambda port: latency_s)
    finding = latency_finding('/dev/ttyUSB0')
    assert finding.level == level and text in finding.text


def test_params_files_are_read_like_ros_reads_them(tmp_path):
    first = tmp_path / 'hardware.yaml'
    first.write_text('hardware:\n  ros__parameters:\n    dynamixel: {port: /dev/ttyUSB0, ids: [1, 2]}\n'
                     '    safety: {torque_limit: [1.0, 1.0]}\nother:\n  ros__parameters: {seed: 3}\n')
    second = tmp_path / 'rig.yaml'
    second.write_text('/**:\n  ros__parameters:\n    dynamixel: {ids: [3, 4]}\n')
    values = load_params_files([first, second])
    assert values == {'dynamixel.port': '/dev/ttyUSB0', 'dynamixel.ids': [3, 4],
                      'safety.torque_limit': [1.0, 1.0]}
    assert flatten({'a': {'b': {'c': 1}}, 'd': 2}) == {'a.b.c': 1, 'd': 2}


@pytest.mark.parametrize(
    ('text', 'message'),
    [('other:\n  ros__parameters: {seed: 3}\n', 'no entry for the hardware node'),
     ('[1, 2]\n', 'a ROS 2 params file expected'), ('a: [1\n', '--params-file')],
)
def test_unusable_params_files_are_one_line(capsys, tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    code, _, err = run(capsys, 'check', '--params-file', str(path))
    assert code == 2 and message in one_line_error(err)


# -- check: against the bus ---------------------------------------------------------------------------------


def params_file(tmp_path, port: str, extra: str = '') -> str:
    path = tmp_path / 'hardware.yaml'
    path.write_text('hardware:\n  ros__parameters:\n    backend: dynamixel\n'
                    f'    dynamixel:\n      port: {port}\n      ids: [1, 2]\n'
                    '      zero_offset_rad: [3.0, 3.2]\n      direction: [1, -1]\n' + extra +
                    '    safety:\n      torque_limit: [1.0, 0.5]\n')
    return str(path)


def test_check_reports_factory_servos_and_writes_nothing(bus, capsys, tmp_path):
    code, out, _ = run(capsys, 'check', '--params-file', params_file(tmp_path, bus.port_name))
    assert code == 1
    assert 'not a USB serial device' in out
    for text in ('operating mode 3 (position)', 'return delay 500 us', 'current limit 1193 LSB',
                 'position limits 0..4095'):
        assert out.count(text) == 2, text
    assert out.strip().endswith('check: 8 mismatches')
    assert {inst for _, inst in instructions(bus)} <= READS


def test_check_agrees_with_what_the_driver_configures(bus, capsys, tmp_path):
    driver = DynamixelDriver(dataclasses.replace(CONFIG, port=bus.port_name), LIMITS)
    driver.open()
    driver.close()
    bus.packet_log.clear()
    code, out, _ = run(capsys, 'check', '--params-file', params_file(tmp_path, bus.port_name))
    assert code == 0, out
    assert 'pan (ID 1) XM430-W350 firmware 48: ok' in out and 'tilt (ID 2) XM430-W350 firmware 48: ok' in out
    assert out.strip().endswith('check: the servos match the settings')
    assert {inst for _, inst in instructions(bus)} <= READS


def test_check_names_a_missing_servo(capsys, tmp_path):
    with EmulatedBus([EmulatedServo(1)]) as bus:
        code, out, _ = run(capsys, 'check', '--params-file', params_file(tmp_path, bus.port_name))
    assert code == 1
    assert 'tilt (ID 2): mismatch: no answer on' in out


def test_check_refuses_wrong_settings_in_one_line(capsys, tmp_path):
    path = params_file(tmp_path, '/dev/ttyUSB0', extra='      baud_rate: 12345\n')
    code, _, err = run(capsys, 'check', '--params-file', path)
    assert code == 1 and 'dynamixel.baud_rate: 12345 is not an X-series rate' in one_line_error(err)


# -- check --node: a running node's parameters --------------------------------------------------------------


@pytest.fixture
def domain(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(free_domain_id()))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def test_check_node_that_is_not_there_is_one_line(domain, capsys):
    code, _, err = run(capsys, 'check', '--node', '/hardware', '--timeout', '0.5')
    assert code == 1
    assert 'node /hardware does not answer' in one_line_error(err)


def test_check_node_reads_the_running_nodes_parameters(domain, bus, capsys):
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('hardware', context=context)
    for name, value in (('dynamixel.port', bus.port_name), ('dynamixel.ids', [1, 2]),
                        ('dynamixel.return_delay_us', 500), ('dynamixel.current_limit_a', [3.20917, 3.20917]),
                        ('safety.position_min', [-0.6, -0.6]), ('backend', 'dynamixel')):
        node.declare_parameter(name, value)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        code, out, _ = run(capsys, 'check', '--node', '/hardware', '--timeout', '10')
    finally:
        executor.shutdown()
        spinner.join(timeout=10)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert not spinner.is_alive()
    # Factory servos against these settings: only the operating mode and the position limits differ.
    assert code == 1
    assert out.count('operating mode 3 (position)') == 2 and out.count('position limits 0..4095') == 2
    assert 'mismatch: return delay' not in out and 'mismatch: current limit' not in out
    assert 'safety.torque_limit unset' in out
    assert out.strip().endswith('check: 4 mismatches')
    assert {inst for _, inst in instructions(bus)} <= READS
