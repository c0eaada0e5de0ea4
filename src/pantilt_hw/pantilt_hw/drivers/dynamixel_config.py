"""Parameters of the ``dynamixel`` backend: the table the hardware node declares and their validation.

``PARAMETERS`` has the shape of the node's own table, ``(name, default or Parameter.Type for "unset",
description, (min, max) or None, read_only)``; :meth:`DynamixelConfig.from_parameters` turns the values
(name → value, None = unset) into a frozen :class:`DynamixelConfig` or refuses them with a
:class:`DynamixelConfigError` whose message starts with the parameter's name.

Joint convention (REP-103 signs are the joints'; the servo counts its own way):
``joint angle = direction · (servo position − zero offset)``, servo position in rad (4096 counts/rev);
joint torque ``τ = direction · Kt · current``. :func:`servo_setup` derives what one servo is configured
with once its model is known (from the ping): Kt, the Current Limit, the position limits, and the
conversions between joint units and the servo's registers.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from rclpy.parameter import Parameter

from pantilt_hw.dynamixel.control_table import (
    BAUD_RATE_CODES,
    BUS_WATCHDOG_LSB_S,
    POSITION_LSB_RAD,
    RETURN_DELAY_LSB_S,
    VELOCITY_LSB_RAD_S,
    ControlTableError,
    ServoModel,
    model_by_name,
)
from pantilt_hw.safety import JOINT_NAMES, SafetyLimits

PREFIX = 'dynamixel.'
#: Bus rates this backend accepts, bit/s: the X-series rates from 57600 up (9600 is too slow for a loop).
BAUD_RATES = tuple(sorted(rate for rate in BAUD_RATE_CODES.values() if rate >= 57600))
#: Largest servo ID a Protocol 2.0 bus can address (253 is reserved, 254 is broadcast).
MAX_ID = 252
#: The Return Delay Time register's largest value (254 LSB of 2 µs).
MAX_RETURN_DELAY_US = 508
#: Highest position count of the single-turn range the position limits live in.
POSITION_MAX_COUNT = 4095

# (name, default or Parameter.Type for "unset", description, (min, max) or None, read_only)
PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None, bool], ...] = (
    ('dynamixel.port', '/dev/ttyUSB0', 'serial port of the servo bus (U2D2 or any RS-485/TTL adapter; a '
     '/dev/serial/by-id/ link survives re-plugging)', None, False),
    ('dynamixel.baud_rate', 1_000_000, f'bus rate, bit/s, one of {list(BAUD_RATES)} (the servos\' Baud '
     'Rate(8) must match)', (BAUD_RATES[0], BAUD_RATES[-1]), False),
    ('dynamixel.ids', [1, 2], 'servo IDs [pan, tilt]', None, False),
    ('dynamixel.model', 'auto', 'servo model name (e.g. XM430-W350), or auto = each servo\'s own from the '
     'model number its ping returns', None, False),
    ('dynamixel.torque_constant_nm_per_a', Parameter.Type.DOUBLE_ARRAY,
     'torque per current [pan, tilt], N·m/A (unset = the model\'s datasheet stall torque / stall current: '
     'approximate, identify it on the rig)', None, False),
    ('dynamixel.direction', [1, 1], '+1 or -1 per joint [pan, tilt]: joint angle = direction · (servo '
     'position - zero offset)', None, False),
    ('dynamixel.zero_offset_rad', [0.0, 0.0], 'servo position at joint angle 0 [pan, tilt], rad (4096 counts '
     'per revolution)', None, False),
    ('dynamixel.current_limit_a', Parameter.Type.DOUBLE_ARRAY,
     'Current Limit(38) [pan, tilt], A (unset = the model\'s maximum; safety.torque_limit / Kt when lower)',
     None, False),
    ('dynamixel.return_delay_us', 0, 'Return Delay Time(9), µs, even (factory 500; 0 is the fastest)',
     (0, MAX_RETURN_DELAY_US), False),
    ('dynamixel.bus_watchdog_s', 0.1, 'Bus Watchdog(98) while enabled, s, a multiple of 20 ms: a servo that '
     'hears no packet for this long stops driving (host killed, cable pulled)', (0.02, 2.54), False),
    ('dynamixel.error_limit', 3, 'consecutive failed read cycles (time-out, CRC error) that latch a fault '
     '(torque off): at 100 Hz, 3 cycles = 30 ms', (1, 1000), False),
    ('dynamixel.timeout_margin_s', 0.002, 'packet time-out beyond the wire time, the return delays and the '
     'USB latency timer, s (scheduling, USB frames)', (0.0002, 0.5), False),
)


class DynamixelConfigError(ValueError):
    """A parameter value the ``dynamixel`` backend cannot run with (message: "dynamixel.<name>: reason")."""


def _fail(name: str, reason: str) -> DynamixelConfigError:
    return DynamixelConfigError(f'{PREFIX}{name}: {reason}')


def _integer(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
            or not float(value).is_integer():
        raise _fail(name, f'an integer expected, got {value!r}')
    return int(value)


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise _fail(name, f'a finite number expected, got {value!r}')
    return float(value)


def _is_array(value: Any) -> bool:
    return not isinstance(value, str | bytes) and hasattr(value, '__len__') and hasattr(value, '__iter__')


def _pair(name: str, value: Any, convert: Callable[[str, Any], Any]) -> tuple[Any, Any]:
    if not _is_array(value):
        raise _fail(name, f'two values [pan, tilt] expected, got {value!r}')
    items = [v.item() if hasattr(v, 'item') else v for v in value]
    if len(items) != 2:
        raise _fail(name, f'two values [pan, tilt] expected, got {len(items)}: {items!r}')
    return convert(name, items[0]), convert(name, items[1])


@dataclass(frozen=True)
class DynamixelConfig:
    """Validated settings of the ``dynamixel`` backend (per joint pairs are [pan, tilt]).

    Attributes:
        port: serial device path.
        baud_rate: bus rate, bit/s (one of ``BAUD_RATES``).
        ids: servo IDs [pan, tilt], distinct, 0 … 252.
        model: 'auto' or a model name of ``control_table.MODELS`` (canonical spelling).
        torque_constant_nm_per_a: Kt per joint, N·m/A (> 0), or None for the model's.
        direction: +1 or −1 per joint.
        zero_offset_rad: servo position at joint angle 0, rad.
        current_limit_a: Current Limit per joint, A (> 0), or None for the model's maximum.
        return_delay_us: Return Delay Time, µs (even, 0 … 508).
        bus_watchdog_s: Bus Watchdog period while enabled, s (1 … 127 × 20 ms).
        error_limit: consecutive failed cycles that latch a fault (≥ 1).
        timeout_margin_s: packet time-out margin, s (> 0).
    """

    port: str = '/dev/ttyUSB0'
    baud_rate: int = 1_000_000
    ids: tuple[int, int] = (1, 2)
    model: str = 'auto'
    torque_constant_nm_per_a: tuple[float, float] | None = None
    direction: tuple[int, int] = (1, 1)
    zero_offset_rad: tuple[float, float] = (0.0, 0.0)
    current_limit_a: tuple[float, float] | None = None
    return_delay_us: int = 0
    bus_watchdog_s: float = 0.1
    error_limit: int = 3
    timeout_margin_s: float = 0.002

    def __post_init__(self) -> None:
        """Normalise the values and refuse wrong ones, naming the parameter."""
        if not isinstance(self.port, str) or not self.port.strip():
            raise _fail('port', f'a device path expected, got {self.port!r}')
        baud = _integer('baud_rate', self.baud_rate)
        if baud not in BAUD_RATES:
            raise _fail('baud_rate', f'{baud} is not an X-series rate, expected one of {list(BAUD_RATES)}')
        ids = _pair('ids', self.ids, _integer)
        for servo_id in ids:
            if not 0 <= servo_id <= MAX_ID:
                raise _fail('ids', f'each ID must be 0 … {MAX_ID}, got {list(ids)}')
        if ids[0] == ids[1]:
            raise _fail('ids', f'pan and tilt need two different IDs, got {list(ids)}')
        if not isinstance(self.model, str):
            raise _fail('model', f"'auto' or a model name expected, got {self.model!r}")
        model = 'auto' if self.model.strip().lower() == 'auto' else self.model
        if model != 'auto':
            try:
                model = model_by_name(model).name
            except ControlTableError as exc:
                raise _fail('model', str(exc).removeprefix('model: ')) from None
        kt = None if self.torque_constant_nm_per_a is None else _pair(
            'torque_constant_nm_per_a', self.torque_constant_nm_per_a, _number)
        if kt is not None and not all(v > 0.0 for v in kt):
            raise _fail('torque_constant_nm_per_a', f'each entry must be > 0 N·m/A, got {list(kt)}')
        direction = _pair('direction', self.direction, _integer_or_raw)
        if any(d not in (1, -1) for d in direction):
            raise _fail('direction', f'each entry must be +1 or -1, got {list(direction)}')
        zero = _pair('zero_offset_rad', self.zero_offset_rad, _number)
        limit = None if self.current_limit_a is None else _pair(
            'current_limit_a', self.current_limit_a, _number)
        if limit is not None and not all(v > 0.0 for v in limit):
            raise _fail('current_limit_a', f'each entry must be > 0 A, got {list(limit)}')
        delay = _integer('return_delay_us', self.return_delay_us)
        if not 0 <= delay <= MAX_RETURN_DELAY_US or delay % 2:
            raise _fail('return_delay_us', f'an even number of µs in 0 … {MAX_RETURN_DELAY_US} expected, '
                        f'got {delay}')
        watchdog = _number('bus_watchdog_s', self.bus_watchdog_s)
        lsb = watchdog / BUS_WATCHDOG_LSB_S
        if abs(lsb - round(lsb)) > 1e-6 or not 1 <= round(lsb) <= 127:
            raise _fail('bus_watchdog_s', f'a multiple of 0.02 s in 0.02 … 2.54 expected, got {watchdog!r}')
        errors = _integer('error_limit', self.error_limit)
        if errors < 1:
            raise _fail('error_limit', f'at least 1 expected, got {errors}')
        margin = _number('timeout_margin_s', self.timeout_margin_s)
        if margin <= 0.0:
            raise _fail('timeout_margin_s', f'a positive duration expected, got {margin!r}')
        normalised = {
            'baud_rate': baud, 'ids': ids, 'model': model, 'direction': direction,
            'torque_constant_nm_per_a': kt, 'zero_offset_rad': zero, 'current_limit_a': limit,
            'return_delay_us': delay, 'bus_watchdog_s': watchdog, 'error_limit': errors,
            'timeout_margin_s': margin}
        for name, value in normalised.items():
            object.__setattr__(self, name, value)

    @property
    def bus_watchdog_lsb(self) -> int:
        """Bus Watchdog(98) value while enabled (20 ms per LSB)."""
        return round(self.bus_watchdog_s / BUS_WATCHDOG_LSB_S)

    @property
    def return_delay_lsb(self) -> int:
        """Return Delay Time(9) value (2 µs per LSB)."""
        return round(self.return_delay_us * 1e-6 / RETURN_DELAY_LSB_S)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> DynamixelConfig:
        """Build from parameter values (``dynamixel.<name>`` → value, None = unset; missing = default).

        Raises:
            DynamixelConfigError: a wrong value, the message starting with the parameter's name.
        """
        kwargs = {}
        for name, default, *_ in PARAMETERS:
            key = name.removeprefix(PREFIX)
            value = values.get(name, None if isinstance(default, Parameter.Type) else default)
            if value is None and not isinstance(default, Parameter.Type):
                raise _fail(key, 'a value is required (only the array parameters may be unset)')
            if isinstance(default, Parameter.Type) and _is_array(value) and len(value) == 0:
                value = None                    # an empty array reads as unset, as the node's other arrays
            kwargs[key] = value
        return cls(**kwargs)


def _integer_or_raw(name: str, value: Any) -> Any:
    """An integer when ``value`` is integral, else the value itself (so the message shows what was given)."""
    try:
        return _integer(name, value)
    except DynamixelConfigError:
        return value


@dataclass(frozen=True)
class ServoSetup:
    """What one servo is configured with, and its unit conversions.

    Attributes:
        joint: 'pan' or 'tilt'.
        id: servo ID.
        model: the servo's model.
        firmware: Firmware Version(6).
        direction: +1 or −1.
        zero_offset_rad: servo position at joint angle 0, rad.
        torque_constant_nm_per_a: Kt, N·m/A.
        current_limit_lsb: Current Limit(38), also the Goal Current clip, LSB.
        position_limits: Min/Max Position Limit, counts.
    """

    joint: str
    id: int
    model: ServoModel
    firmware: int
    direction: int
    zero_offset_rad: float
    torque_constant_nm_per_a: float
    current_limit_lsb: int
    position_limits: tuple[int, int]

    @property
    def torque_per_code_nm(self) -> float:
        """Joint torque of one Goal Current code, N·m (Kt × the model's current LSB)."""
        return self.torque_constant_nm_per_a * self.model.current_lsb_a

    def goal_current_lsb(self, torque_nm: float) -> int:
        """Goal Current (LSB, signed, rounded, clipped to ±Current Limit) for a joint torque (N·m)."""
        lsb = round(self.direction * torque_nm / self.torque_constant_nm_per_a / self.model.current_lsb_a)
        return max(-self.current_limit_lsb, min(self.current_limit_lsb, lsb))

    def joint_state(self, current_lsb: int, velocity_lsb: int,
                    position_count: int) -> tuple[float, float, float]:
        """Joint angle (rad), rate (rad/s) and torque (N·m) from signed present values."""
        angle = self.direction * (position_count * POSITION_LSB_RAD - self.zero_offset_rad)
        rate = self.direction * velocity_lsb * VELOCITY_LSB_RAD_S
        torque = self.direction * self.torque_constant_nm_per_a * current_lsb * self.model.current_lsb_a
        return angle, rate, torque


def position_limit_counts(config: DynamixelConfig, limits: SafetyLimits, j: int) -> tuple[int, int]:
    """Min/Max Position Limit (counts) of joint ``j`` from the safety travel limits.

    The firmware applies them only in the position control modes: in current control (the driver's mode)
    they hold nothing, and the safety layer's travel limits are what keeps the joint in range. They are
    written so that a servo later switched to position control by a tool stays inside. Clipped to the
    single-turn range 0 … 4095.
    """
    direction, zero = config.direction[j], config.zero_offset_rad[j]
    ends = sorted((direction * q + zero) / POSITION_LSB_RAD
                  for q in (limits.position_min[j], limits.position_max[j]))
    low = min(max(math.ceil(ends[0] - 1e-9), 0), POSITION_MAX_COUNT)
    high = min(max(math.floor(ends[1] + 1e-9), 0), POSITION_MAX_COUNT)
    return low, max(low, high)


def servo_setup(config: DynamixelConfig, limits: SafetyLimits, j: int, servo_id: int, model: ServoModel,
                firmware: int) -> ServoSetup:
    """The setup of joint ``j``'s servo of ``model``: Kt, Current Limit, position limits.

    The Current Limit is ``current_limit_a`` (or the model's maximum) or ``torque_limit / Kt``, whichever
    is lower, rounded down to whole LSB.

    Raises:
        DynamixelConfigError: ``current_limit_a`` above the model's maximum or below one LSB.
    """
    joint = JOINT_NAMES[j]
    kt = model.torque_constant_nm_per_a if config.torque_constant_nm_per_a is None \
        else config.torque_constant_nm_per_a[j]
    limit_a = model.current_limit_a if config.current_limit_a is None else config.current_limit_a[j]
    if limit_a > model.current_limit_a * (1.0 + 1e-9):
        raise _fail('current_limit_a', f'{joint} {limit_a:g} A exceeds the {model.name}\'s maximum '
                    f'{model.current_limit_a:.4g} A (servo {servo_id})')
    limit_a = min(limit_a, limits.torque_limit[j] / kt)
    limit_lsb = min(model.current_limit_lsb, math.floor(limit_a / model.current_lsb_a + 1e-9))
    if limit_lsb < 1:
        raise _fail('current_limit_a', f'{joint} limit {limit_a:g} A (with safety.torque_limit) is below one '
                    f'current step ({model.current_lsb_a * 1e3:g} mA) of the {model.name}')
    return ServoSetup(joint=joint, id=servo_id, model=model, firmware=firmware, direction=config.direction[j],
                      zero_offset_rad=config.zero_offset_rad[j], torque_constant_nm_per_a=kt,
                      current_limit_lsb=limit_lsb, position_limits=position_limit_counts(config, limits, j))
