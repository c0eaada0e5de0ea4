"""The hardware node's parameters and their validation into a :class:`HardwareConfig` (ROS-free).

The node declares its own table (:data:`NODE_PARAMETERS`: the backend, the joint-state rate, the safety
limits — the same for every backend) and the table of its backend (``Backend.parameters``, e.g.
``pantilt_hw.drivers.sim.PARAMETERS``); :func:`build_config` validates the values of both into one frozen
configuration, or refuses them with the parameter's name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from rclpy.parameter import Parameter

from pantilt_hw.drivers import BACKENDS, Backend, ParameterRow
from pantilt_hw.safety import SafetyLimits
from pantilt_hw.torque_dither import MAX_HOLD_S

__all__ = ['LIVE_PARAMETERS', 'NODE_PARAMETERS', 'ConfigError', 'HardwareConfig', 'build_config',
           'replace_live']

# (name, default or Parameter.Type for "unset", description, (min, max) or None, read_only)
NODE_PARAMETERS: tuple[ParameterRow, ...] = (
    ('backend', 'sim', f'driver backend, one of {BACKENDS}', None, True),
    ('autostart', True, 'configure and activate at start', None, True),
    ('joint_state_rate_hz', 100.0, 'joint-state and ground-truth rate, Hz', (100.0, 2000.0), False),
    ('diagnostics_period_s', 1.0, '/diagnostics period (wall time), s', (0.1, 60.0), False),
    ('torque_dither', False,
     "write each torque as the code of the amplifiers' grid (servo current or D/A codes) that error feedback "
     'picks, so that the codes average to the command (pantilt_hw.torque_dither); off: the nearest code',
     None, True),
    ('torque_dither_hold_s', 0.0,
     'shortest hold of a dithered code, s (0: a new code at any write): fewer changes of code, each of which '
     "costs the jitter of the bus's latency times one code", (0.0, MAX_HOLD_S), True),
    # safety (pantilt_hw.safety.SafetyLimits)
    ('safety.torque_limit', Parameter.Type.DOUBLE_ARRAY,
     "torque limit [pan, tilt], N·m (unset = the backend's: sim the D/A full scale, dynamixel K_t × Current "
     'Limit when the model or both are set)', None, False),
    ('safety.position_min', [-0.6, -0.6], 'lower travel limit [pan, tilt], rad', None, False),
    ('safety.position_max', [0.6, 0.6], 'upper travel limit [pan, tilt], rad', None, False),
    ('safety.command_timeout_s', 0.3, 'command age that trips the watchdog, s', (1e-3, 60.0), False),
)

#: The node's parameters applied while configured (a backend adds its own, ``Backend.live_parameters``);
#: all others take effect at the next configure.
LIVE_PARAMETERS = frozenset({
    'diagnostics_period_s', 'safety.torque_limit', 'safety.position_min', 'safety.position_max',
    'safety.command_timeout_s'})


class ConfigError(ValueError):
    """A set of parameter values that cannot configure the node."""


@dataclass(frozen=True)
class HardwareConfig:
    """Everything the node needs, validated (built by :func:`build_config`).

    Attributes:
        backend: the backend's name.
        joint_state_rate_hz: joint-state rate, Hz.
        diagnostics_period_s: /diagnostics period (wall time), s.
        torque_dither: dither the torque writes onto the amplifiers' grid (``pantilt_hw.torque_dither``).
        torque_dither_hold_s: the dither's shortest hold of a code, s.
        limits: the safety limits.
        driver: the backend's own configuration (``SimConfig`` for ``sim``).
    """

    backend: str
    joint_state_rate_hz: float
    diagnostics_period_s: float
    driver: Any
    limits: SafetyLimits = field(repr=False)
    torque_dither: bool = False
    torque_dither_hold_s: float = 0.0


def build_config(values: Mapping[str, Any], backend: Backend) -> HardwareConfig:
    """Validate parameter values (name → value; None = unset) into a :class:`HardwareConfig`.

    Args:
        values: the node's and the backend's parameter values.
        backend: the backend the ``backend`` parameter names.

    Raises:
        ConfigError: an inconsistent or invalid value, with the parameter's name.
    """
    v = values
    if v['backend'] not in BACKENDS or v['backend'] != backend.name:
        raise ConfigError(f"backend: unknown backend {v['backend']!r}, expected one of {BACKENDS}")
    try:
        driver = backend.build_config(v)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    torque_limit = v['safety.torque_limit'] or backend.default_torque_limit(driver)
    if not torque_limit:
        raise ConfigError(f'safety.torque_limit: must be set for backend {backend.name} [pan, tilt], N·m')
    try:
        limits = SafetyLimits(
            torque_limit=tuple(torque_limit), position_min=tuple(v['safety.position_min']),
            position_max=tuple(v['safety.position_max']), command_timeout_s=v['safety.command_timeout_s'])
    except ValueError as exc:
        raise ConfigError(f'safety.{exc}') from None
    return HardwareConfig(backend=v['backend'], joint_state_rate_hz=v['joint_state_rate_hz'],
                          diagnostics_period_s=v['diagnostics_period_s'], driver=driver, limits=limits,
                          torque_dither=bool(v.get('torque_dither', False)),
                          torque_dither_hold_s=float(v.get('torque_dither_hold_s', 0.0)))


def replace_live(old: HardwareConfig, new: HardwareConfig, backend: Backend) -> HardwareConfig:
    """``old`` with the live-applicable values of ``new``.

    The backend's own live values (``backend.live_parameters``, fields of its configuration of the same
    names) included.
    """
    driver = old.driver
    if backend.live_parameters:
        driver = replace(driver, **{name: getattr(new.driver, name) for name in backend.live_parameters})
    return replace(old, diagnostics_period_s=new.diagnostics_period_s, driver=driver, limits=new.limits)
