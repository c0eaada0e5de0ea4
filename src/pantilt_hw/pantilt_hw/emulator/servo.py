"""One emulated DYNAMIXEL X-series servo: its control table and the firmware's rules.

The rules follow the ROBOTIS e-Manual (https://emanual.robotis.com/docs/en/dxl/x/xm430-w350/):

- Access: read-only fields and undefined addresses refuse writes with ACCESS; EEPROM (< 64) refuses writes
  while Torque Enable(64) is 1 with ACCESS; a write that cuts a field refuses with DATA_LENGTH; a value
  outside a field's range refuses with DATA_RANGE, a goal beyond its limit (±Current Limit(38), ±PWM
  Limit(36), ±Velocity Limit(44), Min/Max Position Limit in position mode) with DATA_LIMIT (the Protocol
  2.0 page's definitions of the two). A refused write changes nothing.
- Operating Mode(11) note: switching mode resets Goal PWM and Goal Current to PWM Limit and Current Limit,
  Profile Velocity/Acceleration to 0.
- Bus Watchdog(98): with torque on and a value of 1 … 127, no instruction for longer than value × 20 ms
  stops the servo, the field reads -1 and writes to the goal values answer DATA_RANGE until 0 is written.
  Unverified on hardware and modelled pessimistically here: the goal registers keep their values, so the
  servo drives the old Goal Current again as soon as the watchdog is cleared.
- Shutdown(63): a hardware error whose bit is in Shutdown (default 52: overload, electrical shock,
  overheating) turns torque off; only a reboot clears it. Every status packet carries the alert bit while
  Hardware Error Status(70) is non-zero. Writing Torque Enable 1 meanwhile answers RESULT_FAIL (the
  emulator's choice: the manual names no code).
- Present Position(132) is reset to its value within one turn on reboot, when the mode is switched to
  position control and when torque goes on in position control.

Only current control is emulated as a drive: in any other mode ``drive_current_lsb`` is 0.
"""

from __future__ import annotations

import struct
import threading
import time
from collections import deque
from collections.abc import Callable

from pantilt_hw.dynamixel import control_table as ct
from pantilt_hw.dynamixel.control_table import (
    ALERT_BIT,
    EEPROM_END,
    Field,
    HardwareError,
    OperatingMode,
    ServoModel,
    StatusError,
)

TABLE_SIZE = 662
"""Control table bytes, addresses 0 … 661 (Indirect Data 56 is the last)."""
ONE_TURN_LSB = 4096

VELOCITY_I_GAIN = Field('Velocity I Gain', 76, 2)
VELOCITY_P_GAIN = Field('Velocity P Gain', 78, 2)
POSITION_D_GAIN = Field('Position D Gain', 80, 2)
POSITION_I_GAIN = Field('Position I Gain', 82, 2)
POSITION_P_GAIN = Field('Position P Gain', 84, 2)
FEEDFORWARD_2ND_GAIN = Field('Feedforward 2nd Gain', 88, 2)
FEEDFORWARD_1ST_GAIN = Field('Feedforward 1st Gain', 90, 2)
_GAINS = (VELOCITY_I_GAIN, VELOCITY_P_GAIN, POSITION_D_GAIN, POSITION_I_GAIN, POSITION_P_GAIN,
          FEEDFORWARD_2ND_GAIN, FEEDFORWARD_1ST_GAIN)
_ALL_FIELDS = tuple(sorted(ct.FIELDS + _GAINS, key=lambda f: f.address))
_AT: dict[int, Field] = {f.address: f for f in _ALL_FIELDS}
_INSIDE = {a for f in _ALL_FIELDS for a in range(f.address + 1, f.end)}
_SIGNED = {ct.HOMING_OFFSET, ct.BUS_WATCHDOG, ct.GOAL_PWM, ct.GOAL_CURRENT, ct.GOAL_VELOCITY,
           ct.GOAL_POSITION, ct.PRESENT_PWM, ct.PRESENT_CURRENT, ct.PRESENT_VELOCITY, ct.PRESENT_POSITION,
           ct.VELOCITY_TRAJECTORY, ct.POSITION_TRAJECTORY}
# the physics latches a servo's present values every step: its table access goes by the fields' addresses,
# not a Field's dataclass hash (computed at each lookup): 0.72 µs per read against 1.04 µs
_SIGNED_AT = frozenset(f.address for f in _SIGNED)
_GOALS = (ct.GOAL_PWM, ct.GOAL_CURRENT, ct.GOAL_VELOCITY, ct.GOAL_POSITION)
_RANGES: dict[Field, tuple[int, int]] = {
    ct.ID: (0, 252), ct.BAUD_RATE: (0, 7), ct.RETURN_DELAY_TIME: (0, 254), ct.DRIVE_MODE: (0, 15),
    ct.SECONDARY_ID: (0, 255), ct.PROTOCOL_TYPE: (1, 2), ct.HOMING_OFFSET: (-1_044_479, 1_044_479),
    ct.MOVING_THRESHOLD: (0, 1023), ct.TEMPERATURE_LIMIT: (0, 100), ct.PWM_LIMIT: (0, 885),
    ct.VELOCITY_LIMIT: (0, 1023), ct.MAX_POSITION_LIMIT: (0, 4095), ct.MIN_POSITION_LIMIT: (0, 4095),
    ct.SHUTDOWN: (0, 255), ct.TORQUE_ENABLE: (0, 1), ct.LED: (0, 1), ct.STATUS_RETURN_LEVEL: (0, 2),
    ct.BUS_WATCHDOG: (0, 127), ct.PROFILE_ACCELERATION: (0, 32767), ct.PROFILE_VELOCITY: (0, 32767),
    **{gain: (0, 16383) for gain in _GAINS},
}
_GOAL_LIMITS = {ct.GOAL_PWM: ct.PWM_LIMIT, ct.GOAL_CURRENT: ct.CURRENT_LIMIT,
                ct.GOAL_VELOCITY: ct.VELOCITY_LIMIT}
_MODES = frozenset(int(mode) for mode in OperatingMode)
CLEAR_MULTI_TURN = b'\x01\x44\x58\x4c\x22'
"""CLEAR instruction parameters that reset the multi-turn count (Protocol 2.0 page, 'Clear')."""


#: Longest extrapolation of the encoder past the physics' last step, s (a stalled physics thread).
EXTRAPOLATE_MAX_S = 0.02


class ServoError(ValueError):
    """An emulated servo built with impossible settings."""


class EmulatedServo:
    """One X-series servo's control table with the firmware's access rules, watchdog and error latch.

    Thread-safe: the bus thread serves instructions while the physics feeds present values.

    Args:
        servo_id: ID(7), 0 … 252.
        model: a ``ServoModel`` or its name (default XM430-W350).
        firmware_version: Firmware Version(6).
        baud_code: Baud Rate(8) code (factory default is 1, 57600 bit/s; 3 = 1 Mbit/s here).
        return_delay: Return Delay Time(9), 2 µs per LSB (factory 250 = 500 µs).
        velocity_limit: Velocity Limit(44) default, 0.229 rev/min per LSB (XM430-W350's e-Manual value).
        clock: monotonic time source, s (injectable for deterministic tests).
    """

    def __init__(self, servo_id: int = 1, model: ServoModel | str = 'XM430-W350', *,
                 firmware_version: int = 48, baud_code: int = 3, return_delay: int = 250,
                 velocity_limit: int = 350, clock: Callable[[], float] = time.monotonic) -> None:
        """Power the servo on with factory defaults (except the given ID, baud code and return delay)."""
        self.model = ct.model_by_name(model) if isinstance(model, str) else model
        for name, value, (lo, hi) in (('servo_id', servo_id, (0, 252)), ('baud_code', baud_code, (0, 7)),
                                      ('return_delay', return_delay, (0, 254)),
                                      ('firmware_version', firmware_version, (0, 255)),
                                      ('velocity_limit', velocity_limit, (0, 1023))):
            if not lo <= value <= hi:
                raise ServoError(f'{name}: {value} is outside {lo} … {hi}')
        self._firmware = firmware_version
        self._velocity_limit = velocity_limit
        self._clock = clock
        self._lock = threading.RLock()
        self._voltage_range = (110, 300) if self.model.rated_voltage_v > 20 else (95, 160)
        self._table = bytearray(TABLE_SIZE)
        self._factory_reset_eeprom(servo_id, baud_code)
        self._put(ct.RETURN_DELAY_TIME, return_delay)
        self._position_lsb = 0
        self._position_exact: tuple[float, float, float] | None = None   # (counts, counts/s, at s)
        self._turn_base: int | None = None
        self._registered: tuple[int, bytes] | None = None
        self._shutdown = False
        self._tripped = False
        self._last_instruction_s = clock()
        self._drive_changes: deque[tuple[float, int]] = deque(maxlen=4096)   # (from when, current)
        self._drive_from: float | None = None                     # the last take_drive_segments' end
        self._reset_ram()
        self._turn_base = None  # the first set_present fixes the turn the servo powered on in

    # ---- table helpers -------------------------------------------------------------------------------

    def _put(self, field: Field, value: int, table: bytearray | None = None) -> None:
        table = self._table if table is None else table
        address, size = field.address, field.size
        table[address:address + size] = ct.to_unsigned(value, size).to_bytes(size, 'little')

    def _get(self, field: Field, table: bytes | bytearray | None = None) -> int:
        table = self._table if table is None else table
        address, size = field.address, field.size
        raw = int.from_bytes(table[address:address + size], 'little')
        return ct.to_signed(raw, size) if address in _SIGNED_AT else raw

    def _factory_reset_eeprom(self, servo_id: int, baud_code: int) -> None:
        low, high = self._voltage_range
        for field, value in ((ct.MODEL_NUMBER, self.model.model_number),
                             (ct.FIRMWARE_VERSION, self._firmware), (ct.ID, servo_id),
                             (ct.BAUD_RATE, baud_code), (ct.RETURN_DELAY_TIME, 250), (ct.DRIVE_MODE, 0),
                             (ct.OPERATING_MODE, OperatingMode.POSITION), (ct.SECONDARY_ID, 255),
                             (ct.PROTOCOL_TYPE, 2), (ct.HOMING_OFFSET, 0), (ct.MOVING_THRESHOLD, 10),
                             (ct.TEMPERATURE_LIMIT, 80), (ct.MAX_VOLTAGE_LIMIT, high),
                             (ct.MIN_VOLTAGE_LIMIT, low), (ct.PWM_LIMIT, 885),
                             (ct.CURRENT_LIMIT, self.model.current_limit_lsb),
                             (ct.VELOCITY_LIMIT, self._velocity_limit), (ct.MAX_POSITION_LIMIT, 4095),
                             (ct.MIN_POSITION_LIMIT, 0), (ct.SHUTDOWN, 52)):
            self._put(field, value)

    def _reset_ram(self) -> None:
        """RAM at power-on (also after a reboot): the EEPROM area is kept."""
        keep = {ct.PRESENT_CURRENT, ct.PRESENT_VELOCITY, ct.PRESENT_INPUT_VOLTAGE, ct.PRESENT_TEMPERATURE}
        kept = {field: self._get(field) for field in keep}
        self._table[EEPROM_END:] = bytes(TABLE_SIZE - EEPROM_END)
        for field, value in kept.items():
            self._put(field, value)
        if not kept[ct.PRESENT_INPUT_VOLTAGE]:
            self._put(ct.PRESENT_INPUT_VOLTAGE, 120)
            self._put(ct.PRESENT_TEMPERATURE, 40)
        for field, value in ((ct.STATUS_RETURN_LEVEL, 2), (VELOCITY_I_GAIN, 1920), (VELOCITY_P_GAIN, 100),
                             (POSITION_P_GAIN, 800), (ct.GOAL_PWM, self._get(ct.PWM_LIMIT)),
                             (ct.GOAL_CURRENT, self._get(ct.CURRENT_LIMIT))):
            self._put(field, value)
        self._registered = None
        self._shutdown = False
        self._tripped = False
        self._reset_turns()
        self._put(ct.GOAL_POSITION, self._present_position())

    def _reset_turns(self) -> None:
        self._turn_base = self._position_lsb // ONE_TURN_LSB * ONE_TURN_LSB

    def _present_position(self) -> int:
        base = self._turn_base or 0
        position = self._position_lsb
        if self._position_exact is not None:
            exact, rate, at = self._position_exact
            position = round(exact + rate * min(max(0.0, self._clock() - at), EXTRAPOLATE_MAX_S))
        value = position - base + self._get(ct.HOMING_OFFSET)
        return max(-(2**31), min(2**31 - 1, value))

    def _error(self, code: int = 0) -> int:
        return code | (ALERT_BIT if self._table[ct.HARDWARE_ERROR_STATUS.address] else 0)

    # ---- state ---------------------------------------------------------------------------------------

    @property
    def id(self) -> int:
        """ID(7) as it is now (a WRITE can change it)."""
        return self._table[ct.ID.address]

    @property
    def baud_rate(self) -> int:
        """The bit rate Baud Rate(8) selects, bit/s."""
        return ct.BAUD_RATE_CODES[self._table[ct.BAUD_RATE.address]]

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time(9), s."""
        return self._table[ct.RETURN_DELAY_TIME.address] * ct.RETURN_DELAY_LSB_S

    @property
    def status_return_level(self) -> int:
        """Status Return Level(68): 0 ping only, 1 ping and reads, 2 all."""
        return self._table[ct.STATUS_RETURN_LEVEL.address]

    @property
    def torque_enabled(self) -> bool:
        """Torque Enable(64)."""
        return bool(self._table[ct.TORQUE_ENABLE.address])

    @property
    def watchdog_tripped(self) -> bool:
        """True from a Bus Watchdog trip until 0 is written to Bus Watchdog(98)."""
        with self._lock:
            self.tick()
            return self._tripped

    @property
    def watchdog_tripped_now(self) -> bool:
        """The trip as last judged (by an instruction or :meth:`tick`), without judging it again."""
        return self._tripped

    @property
    def hardware_error(self) -> HardwareError:
        """Hardware Error Status(70)."""
        return HardwareError(self._table[ct.HARDWARE_ERROR_STATUS.address])

    def value(self, field: Field) -> int:
        """A field's present value (signed where the control table is signed), as a READ would return it."""
        with self._lock:
            self._refresh()
            return self._get(field)

    # ---- the physics' side ---------------------------------------------------------------------------

    def set_present(self, position_lsb: int, velocity_lsb: int, current_lsb: int, voltage_dv: int = 120,
                    temperature_c: int = 40, position_exact_lsb: float | None = None,
                    position_rate_lsb_s: float = 0.0, at_s: float | None = None) -> None:
        """Feed the measured values.

        With ``position_exact_lsb`` the encoder is read at the instant of each READ, as a real servo's is:
        Present Position is then the whole count nearest to ``position_exact_lsb + position_rate_lsb_s ·
        (now − at_s)`` (at most ``EXTRAPOLATE_MAX_S`` ahead), not the count of the physics' last step
        (up to a step old, a step of jitter on every sample the host stamps at its read).

        Args:
            position_lsb: multi-turn encoder count, 4096 per revolution (continuous, not wrapped).
            velocity_lsb: 0.229 rev/min per LSB.
            current_lsb: the model's current unit (``model.current_lsb_a``).
            voltage_dv: input voltage, 0.1 V per LSB (outside the voltage limits latches INPUT_VOLTAGE).
            temperature_c: °C (above Temperature Limit(31) latches OVERHEATING).
            position_exact_lsb: the true encoder position, counts (None: ``position_lsb`` as it is).
            position_rate_lsb_s: its rate of change, counts/s.
            at_s: the instant of ``position_exact_lsb`` on the servo's clock, s (None: now).
        """
        with self._lock:
            self._position_lsb = int(position_lsb)
            at = self._clock() if at_s is None else at_s
            self._position_exact = None if position_exact_lsb is None else (
                float(position_exact_lsb), float(position_rate_lsb_s), at)
            if self._turn_base is None:
                self._reset_turns()
            self._put(ct.PRESENT_VELOCITY, int(velocity_lsb))
            self._put(ct.PRESENT_CURRENT, int(current_lsb))
            self._put(ct.PRESENT_INPUT_VOLTAGE, int(voltage_dv))
            if not self._get(ct.MIN_VOLTAGE_LIMIT) <= voltage_dv <= self._get(ct.MAX_VOLTAGE_LIMIT):
                self.raise_hardware_error(HardwareError.INPUT_VOLTAGE)
            self.set_temperature(temperature_c)

    def set_temperature(self, temperature_c: int) -> None:
        """Set Present Temperature(146), °C; above Temperature Limit(31) latches OVERHEATING."""
        with self._lock:
            self._put(ct.PRESENT_TEMPERATURE, max(0, min(255, int(temperature_c))))
            if temperature_c > self._get(ct.TEMPERATURE_LIMIT):
                self.raise_hardware_error(HardwareError.OVERHEATING)

    def raise_hardware_error(self, flags: HardwareError) -> None:
        """Latch hardware error bits; those in Shutdown(63) turn torque off until a reboot."""
        with self._lock:
            self._table[ct.HARDWARE_ERROR_STATUS.address] |= int(flags) & 0xFF
            if int(flags) & self._get(ct.SHUTDOWN):
                self._shutdown = True
                self._put(ct.TORQUE_ENABLE, 0)
                self.note_drive()

    def note_drive(self, now: float | None = None) -> None:
        """The current the servo drives may have changed at ``now`` (its clock): it is held from then on.

        The bus thread calls it after each instruction it served and each watchdog judgement, so that a
        Goal Current acts from the instant it arrived (the servo's current loop follows it within its own
        cycle, far below a millisecond), not from the physics thread's next step.
        """
        with self._lock:
            self._record_drive(self._clock() if now is None else now)

    def _record_drive(self, now: float) -> int:
        """Append the current driven now as a change at ``now`` when it differs from the last; return it."""
        value = self._drive_lsb()
        changes = self._drive_changes
        if not changes or changes[-1][1] != value:
            changes.append((max(now, changes[-1][0]) if changes else now, value))
        return value

    def take_drive_segments(self, until: float | None = None) -> list[tuple[float, float]]:
        """The currents driven from the last call to ``until`` (its clock; default now), in order.

        For the physics step that just ended: (fraction of the span, current in the model's unit) per
        stretch the current was constant, the fractions summing to 1. The first call (or an empty span)
        gives the current driven at ``until`` for the whole step. A change not noted (:meth:`note_drive`)
        counts from this call on.
        """
        with self._lock:
            now = self._clock()
            end = now if until is None else until
            value = self._record_drive(now)
            changes = self._drive_changes
            start, self._drive_from = self._drive_from, end
            if start is None or end <= start:
                held = changes[0][1]
                for t, v in changes:
                    if t <= end:
                        held = v
                self._prune_drive(end)
                return [(1.0, float(held))]
            segments: list[tuple[float, float]] = []
            first = changes[0][0]
            if first > start:                         # nothing known before the first change: its value
                segments.append(((min(first, end) - start), float(changes[0][1])))
            for i, (t, v) in enumerate(changes):
                t_next = changes[i + 1][0] if i + 1 < len(changes) else end
                lo, hi = max(t, start), min(t_next, end)
                if hi > lo:
                    segments.append((hi - lo, float(v)))
            self._prune_drive(end)
            span = end - start
            return [(d / span, v) for d, v in segments] or [(1.0, float(value))]

    def take_mean_drive_lsb(self, until: float | None = None) -> float:
        """The mean current driven from the last call to ``until`` (its clock; default now), time-weighted.

        In the model's current unit (:meth:`take_drive_segments`, averaged).
        """
        return sum(share * value for share, value in self.take_drive_segments(until))

    def _prune_drive(self, end: float) -> None:
        """Keep the value in force at ``end`` (as from ``end``) and the changes after it."""
        changes = self._drive_changes
        while len(changes) > 1 and changes[1][0] <= end:
            changes.popleft()
        t, v = changes[0]
        changes[0] = (max(t, end) if t <= end else t, v)

    def _drive_lsb(self) -> int:
        if (not self.torque_enabled or self._tripped or self._shutdown
                or self._get(ct.OPERATING_MODE) != OperatingMode.CURRENT):
            return 0
        limit = self._get(ct.CURRENT_LIMIT)
        return max(-limit, min(limit, self._get(ct.GOAL_CURRENT)))

    def drive_current_lsb(self, tick: bool = True) -> int:
        """The current the servo drives now, in the model's current unit.

        0 with torque off, a tripped watchdog, a shutdown or a mode other than current control; else Goal
        Current(102) within ±Current Limit(38).

        Args:
            tick: judge the Bus Watchdog now (:meth:`tick`) first. A physics thread beside a bus thread
                passes False and leaves the judging to the bus (``EmulatedBus`` ticks after it has served
                what arrived): a stall of the emulating process would otherwise trip the watchdog while
                the host's packets wait unread in the port.
        """
        with self._lock:
            if tick:
                self.tick()
            return self._drive_lsb()

    @property
    def clock(self) -> Callable[[], float]:
        """The servo's clock (monotonic, s)."""
        return self._clock

    def now(self) -> float:
        """The servo's clock now, s (``tick``'s and ``note_instruction``'s time base)."""
        return self._clock()

    def tick(self, now: float | None = None) -> None:
        """Run the Bus Watchdog against the clock (now in the clock's seconds)."""
        with self._lock:
            now = self._clock() if now is None else now
            period = self._get(ct.BUS_WATCHDOG)
            if (self.torque_enabled and not self._tripped and period >= 1
                    and now - self._last_instruction_s > period * ct.BUS_WATCHDOG_LSB_S):
                self._tripped = True
                self._put(ct.BUS_WATCHDOG, -1)
                self.note_drive(now)

    def note_instruction(self, now: float | None = None) -> None:
        """An instruction addressed to this servo (or broadcast) arrived: run the watchdog, then feed it."""
        with self._lock:
            now = self._clock() if now is None else now
            self.tick(now)
            self._last_instruction_s = now

    # ---- instructions (each returns the status packet's error byte) ---------------------------------

    def _refresh(self) -> None:
        self.tick()
        self._put(ct.PRESENT_POSITION, self._present_position())
        self._put(ct.REALTIME_TICK, int(self._clock() * 1000) % 32768)
        moving = abs(self._get(ct.PRESENT_VELOCITY)) > self._get(ct.MOVING_THRESHOLD)
        self._table[ct.MOVING.address] = int(moving)

    def ping(self) -> tuple[int, bytes]:
        """PING: (error byte, model number and firmware version)."""
        with self._lock:
            return self._error(), struct.pack('<HB', self.model.model_number, self._firmware)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """READ: (error byte, data); ACCESS and no data beyond the table."""
        with self._lock:
            if length < 1 or address + length > TABLE_SIZE:
                return self._error(StatusError.ACCESS), b''
            self._refresh()
            return self._error(), bytes(self._table[address:address + length])

    def _check_write(self, address: int, data: bytes, staged: bytearray) -> tuple[int, list[Field]]:
        end = address + len(data)
        if not data or end > TABLE_SIZE:
            return StatusError.ACCESS, []
        fields, pos = [], address
        while pos < end:
            field = _AT.get(pos)
            if field is None:
                return (StatusError.DATA_LENGTH if pos in _INSIDE else StatusError.ACCESS), []
            if field.end > end:
                return StatusError.DATA_LENGTH, []
            if field.read_only or (field.address < EEPROM_END and self.torque_enabled):
                return StatusError.ACCESS, []
            fields.append(field)
            pos = field.end
        for field in fields:
            code = self._check_value(field, self._get(field, staged), staged)
            if code:
                return code, []
        return 0, fields

    def _check_value(self, field: Field, value: int, staged: bytearray) -> int:
        if field in _GOALS and self._tripped:
            return StatusError.DATA_RANGE
        if field == ct.BUS_WATCHDOG and self._tripped and value != 0:
            return StatusError.DATA_RANGE
        if field == ct.TORQUE_ENABLE and value == 1 and self._shutdown:
            return StatusError.RESULT_FAIL
        if field == ct.OPERATING_MODE:
            return 0 if value in _MODES else StatusError.DATA_RANGE
        if field in (ct.MAX_VOLTAGE_LIMIT, ct.MIN_VOLTAGE_LIMIT):
            low, high = self._voltage_range
            return 0 if low <= value <= high else StatusError.DATA_RANGE
        if field == ct.CURRENT_LIMIT:
            return 0 if 0 <= value <= self.model.current_limit_lsb else StatusError.DATA_RANGE
        if field in _GOAL_LIMITS:
            bound = self._get(_GOAL_LIMITS[field], staged)
            return 0 if -bound <= value <= bound else StatusError.DATA_LIMIT
        if field == ct.GOAL_POSITION:
            if self._get(ct.OPERATING_MODE, staged) != OperatingMode.POSITION:
                return 0
            low, high = self._get(ct.MIN_POSITION_LIMIT, staged), self._get(ct.MAX_POSITION_LIMIT, staged)
            return 0 if low <= value <= high else StatusError.DATA_LIMIT
        low, high = _RANGES.get(field, (-(2**31), 2**32))
        return 0 if low <= value <= high else StatusError.DATA_RANGE

    def write(self, address: int, data: bytes) -> int:
        """WRITE: apply the data if every touched field accepts it, else change nothing."""
        with self._lock:
            self.tick()
            staged = bytearray(self._table)
            staged[address:address + len(data)] = data
            code, fields = self._check_write(address, bytes(data), staged)
            if code:
                return self._error(code)
            old_mode, old_torque = self._get(ct.OPERATING_MODE), self.torque_enabled
            self._table[address:address + len(data)] = data
            new_mode = self._get(ct.OPERATING_MODE)
            if ct.OPERATING_MODE in fields and new_mode != old_mode:
                self._put(ct.GOAL_PWM, self._get(ct.PWM_LIMIT))
                self._put(ct.GOAL_CURRENT, self._get(ct.CURRENT_LIMIT))
                self._put(ct.PROFILE_VELOCITY, 0)
                self._put(ct.PROFILE_ACCELERATION, 0)
                if new_mode == OperatingMode.POSITION:
                    self._reset_turns()
            if self.torque_enabled and not old_torque:
                self._last_instruction_s = self._clock()
                if new_mode == OperatingMode.POSITION:
                    self._reset_turns()
            if ct.BUS_WATCHDOG in fields and self._get(ct.BUS_WATCHDOG) == 0:
                self._tripped = False
            self.note_drive()
            return self._error()

    def reg_write(self, address: int, data: bytes) -> int:
        """REG_WRITE: hold a write until ACTION; Registered Instruction(69) reads 1 meanwhile."""
        with self._lock:
            self._registered = (address, bytes(data))
            self._table[ct.REGISTERED_INSTRUCTION.address] = 1
            return self._error()

    def action(self) -> int:
        """ACTION: run the registered write (INSTRUCTION error without one)."""
        with self._lock:
            if self._registered is None:
                return self._error(StatusError.INSTRUCTION)
            address, data = self._registered
            self._registered = None
            self._table[ct.REGISTERED_INSTRUCTION.address] = 0
            return self.write(address, data)

    def reboot(self) -> None:
        """REBOOT: RAM back to power-on values, EEPROM kept, errors cleared, position within one turn."""
        with self._lock:
            self._table[ct.HARDWARE_ERROR_STATUS.address] = 0
            self._reset_ram()
            self._last_instruction_s = self._clock()
            self.note_drive()

    def factory_reset(self, option: int) -> int:
        """FACTORY_RESET: 0xFF all, 0x01 all but ID, 0x02 all but ID and baud rate (then a reboot)."""
        with self._lock:
            if option not in (0xFF, 0x01, 0x02):
                return self._error(StatusError.DATA_RANGE)
            servo_id = 1 if option == 0xFF else self.id
            baud = self._table[ct.BAUD_RATE.address] if option == 0x02 else 1
            error = self._error()
            self._factory_reset_eeprom(servo_id, baud)
            self.reboot()
            return error

    def clear(self, params: bytes) -> int:
        """CLEAR with the multi-turn option: Present Position back within one turn."""
        with self._lock:
            if bytes(params) != CLEAR_MULTI_TURN:
                return self._error(StatusError.DATA_RANGE)
            self._reset_turns()
            return self._error()
