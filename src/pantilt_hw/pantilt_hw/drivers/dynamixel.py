"""The ``dynamixel`` backend: two ROBOTIS X-series servos (Protocol 2.0) in current control on one bus.

Built on the official ``dynamixel_sdk`` (4.1): the servo's absolute encoder plays the paper's RVDT and
Goal Current is the torque command. Parameters and conventions: :mod:`pantilt_hw.drivers.dynamixel_config`
(joint angle = direction · (servo position − zero offset), τ = direction · Kt · current); port timing
and transactions: :mod:`pantilt_hw.drivers.dynamixel_bus`.

Life on the bus:

- *open*: ping both IDs, check their models, Torque Enable 0, read the EEPROM area and Hardware Error
  Status (a latched error refuses the open: only a reboot clears it), write what differs of Return Delay
  Time, Drive Mode (normal direction, no "torque on by goal update"), Operating Mode 0 (current), Current
  Limit and Min/Max Position Limit (EEPROM wears: equal values are not rewritten), then Bus Watchdog 0
  and Goal Current 0; one sync read for a first sample.
- *enable*: Bus Watchdog 0 (clears a trip), Goal Current 0 (changing the operating mode set it to the
  Current Limit), Torque Enable 1, Bus Watchdog ``bus_watchdog_s``: from then on a servo that hears no
  packet for that long stops driving by itself (host killed, cable pulled).
- each cycle: one GroupSyncRead of Present Current/Velocity/Position (126…135) of both servos, one
  GroupSyncWrite of both Goal Currents (102).
- *disable*, *close* and every fault: Goal Current 0, then Torque Enable 0 on both (a sync write each,
  then Torque Enable 0 to each servo with its status packet to confirm).

Faults latch (torque off, :meth:`PanTiltDriver.set_fault`): ``error_limit`` consecutive failed read cycles
(time-outs, CRC errors, status errors), a status packet's alert bit (Hardware Error Status decoded), a
tripped Bus Watchdog, the port vanishing. :meth:`DynamixelDriver.recover` reopens and configures the bus
again and never enables torque. The tilt axis has no brake: with torque off only the gear train's
friction holds it against the camera's weight (docs/hardware.md, "Torque off").

One thread owns the port: the SDK's ``is_using`` flag is no lock, so the driver records the thread that
opened it and refuses calls from any other (``diagnostics`` excepted).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncWrite

from pantilt_hw.drivers.base import DriverError, DriverState, JointSample, PanTiltDriver
from pantilt_hw.drivers.dynamixel_bus import (
    PORT_ERRORS,
    STATUS_BYTES,
    Bus,
    BusPort,
    PortLostError,
    SyncReadWithErrors,
    TransactionError,
    describe_result,
    describe_status_error,
)
from pantilt_hw.drivers.dynamixel_config import (
    MAX_RETURN_DELAY_US,
    DynamixelConfig,
    DynamixelConfigError,
    ServoSetup,
    servo_setup,
)
from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.safety import JOINT_NAMES, SafetyLimits
from pantilt_hw.torque_dither import TorqueGrid

#: Attempts of each configuration transaction (ping, read, write) before open/enable fails.
ATTEMPTS = 3
#: Least time-out margin of the configuration transactions (open, recover, enable), s: they are not timed,
#: so a scheduling hiccup of the host (or of an emulator) must not fail them; the cycles use
#: ``dynamixel.timeout_margin_s``.
SETUP_MARGIN_S = 0.05
#: How often the Bus Watchdog registers are read while enabled, s (a trip stops a servo silently).
WATCHDOG_CHECK_PERIOD_S = 0.25
#: Drive Mode(10) bits the driver clears: 0 = reverse direction (``direction`` does that), 3 = torque on
#: by goal update (firmware ≥ 45: a Goal Current write would switch torque on).
DRIVE_MODE_CLEARED = 0x01 | 0x08
#: The sync read's block (address, length): Present Current (2), Present Velocity (4), Present Position (4).
STATE_BLOCK = (ct.PRESENT_CURRENT.address, ct.PRESENT_POSITION.end - ct.PRESENT_CURRENT.address)
#: The configuration read (address, length): address 0 through Hardware Error Status(70).
CONFIG_BLOCK = (0, ct.HARDWARE_ERROR_STATUS.end)
#: Bus Watchdog(98) once tripped (−1).
WATCHDOG_TRIPPED = 0xFF


@dataclass
class BusCounters:
    """What the bus did, for /diagnostics (a cycle is one sync read)."""

    cycles: int = 0
    failed_cycles: int = 0
    consecutive_failures: int = 0
    crc_errors: int = 0
    timeouts: int = 0
    other_failures: int = 0
    writes: int = 0
    faults: int = 0
    recoveries: int = 0
    last_read_s: float = math.nan
    last_write_s: float = math.nan


class DynamixelDriver(PanTiltDriver):
    """Two X-series servos [pan, tilt] on one bus, in current control (see the module docstring).

    Args:
        config: bus, servo and conversion settings.
        limits: the safety limits (torque limit → Current Limit; travel → Min/Max Position Limit).
        clock: the time base of the samples' stamps, s (wall clock by default).
        port_factory: makes the port handler for a device path (tests wrap :class:`BusPort`).
    """

    def __init__(self, config: DynamixelConfig, limits: SafetyLimits, clock: Callable[[], float] = time.time,
                 port_factory: Callable[[str], BusPort] = BusPort) -> None:
        """Closed; nothing is touched before :meth:`open`."""
        super().__init__()
        self.config = config
        self.limits = limits
        self._clock = clock
        self._port_factory = port_factory
        self._bus: Bus | None = None
        self._sync_read: SyncReadWithErrors | None = None
        self._sync_write: GroupSyncWrite | None = None
        self._owner: threading.Thread | None = None
        self._faulting = False
        self._touched = False                    # this connection wrote to a servo (torque off on failure)
        self._torque_off_confirmed = False       # both servos acked Torque Enable 0 since the last enable
        self._watchdog_due = math.inf
        self.servos: tuple[ServoSetup, ...] = ()
        self.counters = BusCounters()
        self.hardware_error = [0, 0]
        self.bus_watchdog = [0, 0]
        self.latency_timer_s: float | None = None
        self.low_latency = False
        self.last_fault = ''
        self.last_recover_error = ''
        self.torque_off_unconfirmed = ''
        nan2 = np.full(2, math.nan)
        self._sample = JointSample(math.nan, nan2, nan2.copy(), nan2.copy())

    # -- public extras ------------------------------------------------------------------------------
    def set_fault(self, reason: str) -> None:
        """Latch a fault: torque off on the bus as far as it answers; the first reason is kept."""
        if self._state is DriverState.FAULT or self._faulting:
            return
        self._faulting = True
        try:
            self.counters.faults += 1
            self.last_fault = reason
            super().set_fault(reason)
        finally:
            self._faulting = False

    def disable(self) -> None:
        """Goal Current 0, then torque off; a servo that does not confirm it latches a fault."""
        super().disable()
        if self.torque_off_unconfirmed and self._state is DriverState.OPEN:
            self.set_fault(self.torque_off_unconfirmed)

    def recover(self) -> bool:
        """After a fault, reopen and configure the bus again; torque stays off.

        Returns:
            True when the bus is back (state OPEN, fault cleared; torque comes on only with ``enable``),
            False while it is not (the reason in ``last_recover_error`` and the diagnostics). A latched
            hardware error is never back: it needs a reboot of the servo.
        """
        if self._state is not DriverState.FAULT:
            return self._state is not DriverState.CLOSED
        self._check_thread('recover')
        self._disconnect(torque_off=True)
        try:
            self._connect()
        except DriverError as exc:
            self.last_recover_error = str(exc)
            self._disconnect(torque_off=self._touched)
            return False
        self.last_recover_error = ''
        self.counters.recoveries += 1
        self.clear_fault()
        return True

    def sync_read_timeout_s(self) -> float:
        """The packet time-out of one cycle's sync read, s (nan while closed)."""
        if self._bus is None:
            return math.nan
        n = len(self.config.ids)
        return self._bus.port.packet_timeout_s(14 + n, n * (STATUS_BYTES + STATE_BLOCK[1]))

    @property
    def torque_grid(self) -> TorqueGrid | None:
        """The servos' Goal Current codes as joint torques, within ±Current Limit (None before configure)."""
        if len(self.servos) != 2:
            return None
        pan, tilt = self.servos
        return TorqueGrid(lsb_nm=(pan.torque_per_code_nm, tilt.torque_per_code_nm),
                          code_min=(-pan.current_limit_lsb, -tilt.current_limit_lsb),
                          code_max=(pan.current_limit_lsb, tilt.current_limit_lsb))

    def diagnostics(self) -> dict[str, str]:
        """Key/values for /diagnostics (any thread may call it)."""
        c, cfg = self.counters, self.config
        latency = self.latency_timer_s
        if latency is None:
            latency_text = 'n/a (not a USB serial adapter)'
        else:
            slow = ' (above 1 ms: each reply waits for it; set it to 1, docs/hardware.md)'
            latency_text = f'{latency * 1e3:g} ms' + (slow if latency > 1e-3 else '')
        cycle = c.last_read_s + (0.0 if math.isnan(c.last_write_s) else c.last_write_s)
        timeout = self.sync_read_timeout_s()
        return {
            'port': cfg.port, 'baud rate': str(cfg.baud_rate), 'ids': f'pan {cfg.ids[0]}, tilt {cfg.ids[1]}',
            'model': ', '.join(s.model.name for s in self.servos) or f'{cfg.model} (not open)',
            'firmware': ', '.join(str(s.firmware) for s in self.servos) or 'n/a',
            'latency timer': latency_text, 'low latency mode': 'on' if self.low_latency else 'off',
            'sync read timeout (ms)': 'n/a' if math.isnan(timeout) else f'{timeout * 1e3:.3f}',
            'cycles': str(c.cycles), 'failed cycles': str(c.failed_cycles),
            'consecutive failures': str(c.consecutive_failures), 'crc errors': str(c.crc_errors),
            'timeouts': str(c.timeouts), 'other failures': str(c.other_failures),
            'last cycle time (ms)': 'n/a' if math.isnan(cycle) else f'{cycle * 1e3:.3f}',
            'hardware error status': ', '.join(
                f'{j} 0x{v:02x}' + (f' ({ct.describe_hardware_error(v)})' if v else '')
                for j, v in zip(JOINT_NAMES, self.hardware_error)),
            'bus watchdog': f'{cfg.bus_watchdog_s:g} s while enabled; register ' + ', '.join(
                f'{j} {"tripped" if v == WATCHDOG_TRIPPED else v}'
                for j, v in zip(JOINT_NAMES, self.bus_watchdog)),
            'torque off': self.torque_off_unconfirmed or 'confirmed',
            'faults': str(c.faults), 'last fault': self.last_fault or 'none',
            'recoveries': str(c.recoveries), 'last recover error': self.last_recover_error or 'none',
        }

    # -- hooks --------------------------------------------------------------------------------------
    def _do_open(self) -> None:
        self._owner = threading.current_thread()
        try:
            self._connect()
        except BaseException:
            self._disconnect(torque_off=self._touched)
            self._owner = None
            raise

    def _do_close(self) -> None:
        self._check_thread('close')
        self._disconnect(torque_off=not self._torque_off_confirmed)
        self._owner = None

    def _do_enable(self) -> None:
        self._check_thread('enable')
        if self._bus is None:
            raise DriverError(f'dynamixel: enable: port {self.config.port} is not open')
        alerts = []
        self._torque_off_confirmed = False
        port = self._bus.port
        try:
            self._set_timing(port, setup=True)
            for field, value in ((ct.BUS_WATCHDOG, 0), (ct.GOAL_CURRENT, 0), (ct.TORQUE_ENABLE, 1),
                                 (ct.BUS_WATCHDOG, self.config.bus_watchdog_lsb)):
                for servo in self.servos:
                    if self._bus.write(servo.id, field, value, attempts=ATTEMPTS) & ct.ALERT_BIT:
                        alerts.append(servo.id)
        except (TransactionError, PortLostError) as exc:
            self._set_timing(port, setup=False)
            self._torque_off()
            raise DriverError(f'dynamixel: enable failed (torque off again): {exc}') from None
        self._set_timing(port, setup=False)
        if alerts:
            self._torque_off()
            raise DriverError(f'dynamixel: enable refused: servo {alerts[0]} reports a hardware error '
                              f'(alert bit; torque off again)')
        self.bus_watchdog = [self.config.bus_watchdog_lsb] * 2
        self._watchdog_due = time.monotonic() + WATCHDOG_CHECK_PERIOD_S

    def _do_disable(self) -> None:
        self._check_thread('disable')
        self._torque_off()

    def _do_write_torque(self, torque: np.ndarray) -> None:
        self._check_thread('write_torque')
        if self._bus is None or self._sync_write is None:
            if np.any(torque != 0.0):
                raise DriverError(f'dynamixel: write_torque: port {self.config.port} is not open')
            return                                    # zero torque to a lost bus: nothing to drive
        for servo, tau in zip(self.servos, torque):
            lsb = ct.to_unsigned(servo.goal_current_lsb(float(tau)), 2)
            self._sync_write.changeParam(servo.id, [lsb & 0xFF, lsb >> 8])
        t0 = time.perf_counter()
        try:
            result = self._bus.call(self._sync_write.txPacket)
        except PortLostError:
            self._lose_port()
            return
        self.counters.last_write_s = time.perf_counter() - t0
        self.counters.writes += 1
        if result != COMM_SUCCESS:
            self._count_failure(f'sync write: {describe_result(result)}', result)

    def _do_read_state(self) -> JointSample:
        self._check_thread('read_state')
        if self._bus is None or self._sync_read is None:
            self.set_fault(f'dynamixel: port {self.config.port} lost')   # no-op when already faulted
            return self._sample
        try:
            result, stamp = self._sync_read_cycle()
        except PortLostError:
            self._lose_port()
            return self._sample
        if result != COMM_SUCCESS:
            self._count_failure(describe_result(result), result)
            return self._sample
        sample, alerts, status_errors = self._decode(stamp)
        if alerts and self._state is not DriverState.FAULT:
            self._hardware_fault(alerts[0])
        if status_errors:
            self._count_failure('; '.join(status_errors), None)
            return self._sample
        self.counters.consecutive_failures = 0
        self._sample = sample
        if self._state is DriverState.ENABLED and time.monotonic() >= self._watchdog_due:
            self._check_bus_watchdog()
        return sample

    # -- cycle --------------------------------------------------------------------------------------
    def _sync_read_cycle(self) -> tuple[int, float]:
        """One sync read of both servos' state block: the SDK result and the stamp (request sent, s)."""
        t0 = time.perf_counter()
        stamp = self._clock()
        result = self._bus.call(self._sync_read.txRxPacket)
        self.counters.last_read_s = time.perf_counter() - t0
        self.counters.cycles += 1
        return result, stamp

    def _decode(self, stamp: float) -> tuple[JointSample, list[int], list[str]]:
        """The sample of the last sync read, the joints whose alert bit is set, the other status errors."""
        position, velocity, effort = np.empty(2), np.empty(2), np.empty(2)
        alerts, status_errors = [], []
        for j, servo in enumerate(self.servos):
            error = self._sync_read.errors.get(servo.id, 0)
            if error & ct.ALERT_BIT:
                alerts.append(j)
            if error & ~ct.ALERT_BIT:
                status_errors.append(f'servo {servo.id} status error {describe_status_error(error)}')
            # Present Current (int16), Velocity (int32), Position (int32): two's complement on the wire.
            values = struct.unpack('<hii', bytes(self._sync_read.data_dict[servo.id]))
            position[j], velocity[j], effort[j] = servo.joint_state(*values)
        return JointSample(stamp, position, velocity, effort), alerts, status_errors

    # -- connection ---------------------------------------------------------------------------------
    def _connect(self) -> None:
        """Open the port, find and configure both servos, take a first sample (torque off throughout).

        Raises:
            DriverError: the port, a servo or a setting is wrong (the message says which and where).
        """
        cfg = self.config
        where = f'on {cfg.port} at {cfg.baud_rate} baud'
        port = self._port_factory(cfg.port)
        port.set_timing(len(cfg.ids) * MAX_RETURN_DELAY_US * 1e-6,    # whatever Return Delay Time is set now
                        max(cfg.timeout_margin_s, SETUP_MARGIN_S))
        try:
            opened = port.setBaudRate(cfg.baud_rate)
        except PORT_ERRORS as exc:
            port.closePort()
            raise DriverError(f'dynamixel: cannot open {cfg.port}: {exc}') from None
        if not opened:
            raise DriverError(f'dynamixel: {cfg.port} refuses {cfg.baud_rate} baud')
        self._bus = bus = Bus(port)
        self._touched = False
        self.latency_timer_s, self.low_latency = port.latency_timer_s, port.low_latency
        try:
            models = [self._ping(servo_id, where) for servo_id in cfg.ids]
            self._touched = True
            for servo_id in cfg.ids:
                bus.write(servo_id, ct.TORQUE_ENABLE, 0, attempts=ATTEMPTS)
            tables = [bus.read(servo_id, *CONFIG_BLOCK, attempts=ATTEMPTS) for servo_id in cfg.ids]
            self.hardware_error = [table[ct.HARDWARE_ERROR_STATUS.address] for table in tables]
            for servo_id, error in zip(cfg.ids, self.hardware_error):
                if error:
                    raise DriverError(
                        f'dynamixel: servo {servo_id} hardware error: {ct.describe_hardware_error(error)} '
                        f'(torque is off; only a reboot clears it: power-cycle the servo or send it Reboot, '
                        f'then re-reference the position)')
            self.servos = tuple(self._configure(j, servo_id, model, table)
                                for j, (servo_id, model, table) in enumerate(zip(cfg.ids, models, tables)))
            for servo in self.servos:
                bus.write(servo.id, ct.BUS_WATCHDOG, 0, attempts=ATTEMPTS)
                bus.write(servo.id, ct.GOAL_CURRENT, 0, attempts=ATTEMPTS)
            self.bus_watchdog = [0, 0]
            self._set_timing(port, setup=True)
            self._sync_read = SyncReadWithErrors(port, bus.packet_handler, *STATE_BLOCK)
            self._sync_write = GroupSyncWrite(port, bus.packet_handler, ct.GOAL_CURRENT.address,
                                              ct.GOAL_CURRENT.size)
            for servo_id in cfg.ids:
                self._sync_read.addParam(servo_id)
                self._sync_write.addParam(servo_id, [0, 0])
            self._sample = self._first_sample(where)
            self._set_timing(port, setup=False)
        except PortLostError as exc:
            raise DriverError(f'dynamixel: port {cfg.port} lost while configuring ({exc})') from None
        except TransactionError as exc:
            raise DriverError(f'dynamixel: configuring the servos {where} failed: {exc}') from None
        self.counters.consecutive_failures = 0
        self.torque_off_unconfirmed = ''
        self._torque_off_confirmed = True         # Torque Enable 0 and Goal Current 0 acknowledged above

    def _set_timing(self, port: BusPort, setup: bool) -> None:
        """Time-outs for the configured return delays: the cycles' margin, or the configuration's."""
        margin = max(self.config.timeout_margin_s, SETUP_MARGIN_S) if setup else self.config.timeout_margin_s
        port.set_timing(len(self.config.ids) * self.config.return_delay_us * 1e-6, margin)

    def _first_sample(self, where: str) -> JointSample:
        reason = ''
        for _ in range(ATTEMPTS):
            result, stamp = self._sync_read_cycle()
            if result != COMM_SUCCESS:
                reason = describe_result(result)
                continue
            sample, alerts, status_errors = self._decode(stamp)
            if not alerts and not status_errors:
                return sample
            reason = '; '.join(status_errors) or 'alert bit set'
        raise DriverError(f'dynamixel: sync read of both servos fails {where} ({reason})')

    def _ping(self, servo_id: int, where: str) -> ct.ServoModel:
        """The model of the servo answering ``servo_id``, checked against ``dynamixel.model``."""
        try:
            number = self._bus.ping(servo_id, attempts=ATTEMPTS)
        except TransactionError as exc:
            raise DriverError(f'dynamixel: no servo with ID {servo_id} {where} (ping: {exc})') from None
        model = ct.MODELS.get(number)
        if model is None:
            known = ', '.join(sorted(m.name for m in ct.MODELS.values()))
            raise DriverError(f'dynamixel: servo {servo_id} {where} has model number {number}, which this '
                              f'driver does not know (known: {known})')
        if self.config.model != 'auto' and model.name != self.config.model:
            raise DriverError(f'dynamixel: servo {servo_id} {where} is a {model.name} (model number '
                              f'{number}), but dynamixel.model is {self.config.model}')
        return model

    def _configure(self, j: int, servo_id: int, model: ct.ServoModel, table: list[int]) -> ServoSetup:
        """Write what differs of the EEPROM settings of joint ``j`` (torque is off)."""
        try:
            firmware = table[ct.FIRMWARE_VERSION.address]
            setup = servo_setup(self.config, self.limits, j, servo_id, model, firmware)
        except DynamixelConfigError as exc:
            raise DriverError(str(exc)) from None
        low, high = setup.position_limits
        wanted = ((ct.RETURN_DELAY_TIME, self.config.return_delay_lsb),
                  (ct.DRIVE_MODE, _field(table, ct.DRIVE_MODE) & ~DRIVE_MODE_CLEARED),
                  (ct.OPERATING_MODE, int(ct.OperatingMode.CURRENT)),
                  (ct.CURRENT_LIMIT, setup.current_limit_lsb),
                  (ct.MAX_POSITION_LIMIT, high), (ct.MIN_POSITION_LIMIT, low))
        for field, value in wanted:
            if _field(table, field) != value:
                self._bus.write(servo_id, field, value, attempts=ATTEMPTS)
        return setup

    def _disconnect(self, torque_off: bool) -> None:
        """Torque off (when asked and the port is there), then close the port; never raises."""
        if self._bus is not None:
            if torque_off:
                self._torque_off()
            self._bus.port.closePort()
        self._bus, self._sync_read, self._sync_write = None, None, None
        self._watchdog_due = math.inf

    def _torque_off(self) -> None:
        """Goal Current 0, then Torque Enable 0 on both servos: sync writes, then confirmed one by one."""
        if self._bus is None:
            return
        ids = [servo.id for servo in self.servos] or list(self.config.ids)
        unconfirmed = []
        try:
            self._bus.broadcast_zero(ids, ct.GOAL_CURRENT)
            self._bus.broadcast_zero(ids, ct.TORQUE_ENABLE)
            for servo_id in ids:
                try:
                    self._bus.write(servo_id, ct.TORQUE_ENABLE, 0, attempts=2)
                except TransactionError as exc:
                    unconfirmed.append(f'servo {servo_id} ({exc})')
        except PortLostError:
            self._lose_port()
            return
        self._torque_off_confirmed = not unconfirmed
        self.torque_off_unconfirmed = '' if not unconfirmed else (
            f'dynamixel: torque off not confirmed by {", ".join(unconfirmed)}; a servo that hears nothing '
            f'stops driving after its bus watchdog ({self.config.bus_watchdog_s:g} s)')

    # -- faults -------------------------------------------------------------------------------------
    def _count_failure(self, reason: str, result: int | None) -> None:
        c = self.counters
        c.failed_cycles += 1
        c.consecutive_failures += 1
        if result == COMM_RX_TIMEOUT:
            c.timeouts += 1
        elif result == COMM_RX_CORRUPT:
            c.crc_errors += 1
        else:
            c.other_failures += 1
        if c.consecutive_failures >= self.config.error_limit:
            self.set_fault(f'dynamixel: {c.consecutive_failures} consecutive failed cycles on '
                           f'{self.config.port} (last: {reason})')

    def _hardware_fault(self, j: int) -> None:
        servo_id = self.servos[j].id
        try:
            value = self._bus.read(servo_id, ct.HARDWARE_ERROR_STATUS.address, 1, attempts=2)[0]
        except TransactionError as exc:
            detail = f'alert bit set, Hardware Error Status unreadable ({exc})'
        except PortLostError:
            self._lose_port()
            return
        else:
            self.hardware_error[j] = value
            detail = ct.describe_hardware_error(value) or 'alert bit set, Hardware Error Status 0'
        self.set_fault(f'dynamixel: servo {servo_id} hardware error: {detail}')

    def _check_bus_watchdog(self) -> None:
        self._watchdog_due = time.monotonic() + WATCHDOG_CHECK_PERIOD_S
        for j, servo in enumerate(self.servos):
            try:
                self.bus_watchdog[j] = self._bus.read(servo.id, ct.BUS_WATCHDOG.address, 1, attempts=1)[0]
            except TransactionError:
                continue                              # the next sync read counts a broken bus
            except PortLostError:
                self._lose_port()
                return
            if self.bus_watchdog[j] == WATCHDOG_TRIPPED:
                self.set_fault(f'dynamixel: servo {servo.id} bus watchdog tripped (no packet for '
                               f'{self.config.bus_watchdog_s:g} s): it stopped driving; activate again')
                return

    def _lose_port(self) -> None:
        """The device vanished: drop it and latch the fault."""
        if self._bus is not None:
            self._bus.port.closePort()
        self._bus, self._sync_read, self._sync_write = None, None, None
        if self._state is not DriverState.CLOSED:           # while opening, the open itself fails
            self.set_fault(f'dynamixel: port {self.config.port} lost')

    def _check_thread(self, operation: str) -> None:
        owner = self._owner
        if owner is not None and owner is not threading.current_thread():
            raise DriverError(f'dynamixel: {operation} called from thread {threading.current_thread().name!r}'
                              f', but thread {owner.name!r} owns the port (it opened it): one thread per bus')


def _field(table: list[int], field: ct.Field) -> int:
    """The unsigned value of ``field`` in a control-table block read from address 0."""
    return int.from_bytes(bytes(table[field.address:field.end]), 'little')
