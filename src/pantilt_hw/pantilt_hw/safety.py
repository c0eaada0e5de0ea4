"""The hardware layer's safety rules, the same for every backend.

- A torque command is two finite numbers ``[pan, tilt]`` (N·m); anything else is dropped with a reason
  and counted, never applied (:func:`validate_command`).
- Each joint's torque is clipped to ``±torque_limit`` (:func:`clip_torque`).
- A joint at or past a travel limit gets no torque that pushes it further out (:func:`apply_travel_limits`);
  torque back towards the range is kept.
- A command older than ``command_timeout_s`` is stale: zero torque and one trip event; the next fresh
  command recovers (:class:`CommandWatchdog`). The time base is whatever the caller's clock is (sim time
  in simulation mode).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

N_JOINTS = 2
JOINT_NAMES = ('pan', 'tilt')


class SafetyError(ValueError):
    """An invalid safety limit."""


def _pair(name: str, value: Sequence[float]) -> tuple[float, float]:
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise SafetyError(f'{name}: two numbers [pan, tilt] expected, got {value!r}') from None
    if len(pair) != N_JOINTS or not all(math.isfinite(v) for v in pair):
        raise SafetyError(f'{name}: two finite numbers [pan, tilt] expected, got {value!r}')
    return pair  # type: ignore[return-value]


@dataclass(frozen=True)
class SafetyLimits:
    """Limits per joint [pan, tilt].

    Attributes:
        torque_limit: largest torque magnitude per joint, N·m (> 0).
        position_min: lower travel limit per joint, rad.
        position_max: upper travel limit per joint, rad (> position_min).
        command_timeout_s: age after which a command is stale, s (> 0; default 3 control periods of the
            paper's 10 Hz loop).
    """

    torque_limit: tuple[float, float]
    position_min: tuple[float, float] = (-0.6, -0.6)
    position_max: tuple[float, float] = (0.6, 0.6)
    command_timeout_s: float = 0.3

    def __post_init__(self) -> None:
        """Normalise to float pairs and refuse inconsistent limits, naming the joint."""
        for name in ('torque_limit', 'position_min', 'position_max'):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        for joint, limit in zip(JOINT_NAMES, self.torque_limit):
            if limit <= 0.0:
                raise SafetyError(f'torque_limit: {joint} must be > 0 N·m, got {limit!r}')
        for joint, low, high in zip(JOINT_NAMES, self.position_min, self.position_max):
            if not low < high:
                raise SafetyError(
                    f'position_min/position_max: {joint} needs min < max, got {low!r} ≥ {high!r}')
        if not (math.isfinite(self.command_timeout_s) and self.command_timeout_s > 0.0):
            raise SafetyError(
                f'command_timeout_s: a positive duration expected, got {self.command_timeout_s!r}')


class CommandStatus(IntEnum):
    """Outcome of checking one torque command."""

    ACCEPTED = 0
    WRONG_LENGTH = 1
    NON_FINITE = 2


@dataclass(frozen=True)
class CommandCheck:
    """A checked command: the torque when accepted, else the reason it was dropped."""

    status: CommandStatus
    torque: np.ndarray | None
    reason: str = ''

    @property
    def accepted(self) -> bool:
        """True when the command may be applied."""
        return self.status is CommandStatus.ACCEPTED


def validate_command(data: Sequence[float]) -> CommandCheck:
    """Check a ``[pan, tilt]`` torque command (N·m).

    Args:
        data: the command's values (e.g. ``Float64MultiArray.data``).

    Returns:
        ACCEPTED with the torque, or WRONG_LENGTH / NON_FINITE with a reason.
    """
    values = np.asarray(data, dtype=float).reshape(-1)
    if values.shape != (N_JOINTS,):
        return CommandCheck(CommandStatus.WRONG_LENGTH, None,
                            f'{N_JOINTS} values [pan, tilt] expected, got {values.size}')
    if not np.all(np.isfinite(values)):
        return CommandCheck(CommandStatus.NON_FINITE, None, f'non-finite value in {values.tolist()}')
    return CommandCheck(CommandStatus.ACCEPTED, values.copy())


def clip_torque(torque: ArrayLike, torque_limit: ArrayLike) -> np.ndarray:
    """Clip each joint's torque to ±its limit (N·m)."""
    limit = np.asarray(torque_limit, dtype=float)
    return np.clip(np.asarray(torque, dtype=float), -limit, limit)


def apply_travel_limits(torque: ArrayLike, position: ArrayLike, position_min: ArrayLike,
                        position_max: ArrayLike) -> np.ndarray:
    """Zero the torque of a joint at or past a travel limit that pushes it further out.

    Args:
        torque: torque per joint, N·m (positive drives the joint angle up).
        position: joint angle per joint, rad.
        position_min: lower travel limit per joint, rad.
        position_max: upper travel limit per joint, rad.

    Returns:
        The torque with the outward components of limited joints set to zero.
    """
    tau = np.array(torque, dtype=float)
    q = np.asarray(position, dtype=float)
    outward = ((q >= np.asarray(position_max, dtype=float)) & (tau > 0.0)) | (
        (q <= np.asarray(position_min, dtype=float)) & (tau < 0.0))
    tau[outward] = 0.0
    return tau


class WatchdogEvent(IntEnum):
    """A change of the watchdog's state."""

    NONE = 0
    TRIPPED = 1
    RECOVERED = 2


class CommandWatchdog:
    """Declares commands stale when none arrived for ``timeout_s``.

    Args:
        timeout_s: largest command age, s.
    """

    def __init__(self, timeout_s: float) -> None:
        """Start with no command received (stale, but not a trip)."""
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise SafetyError(f'command_timeout_s: a positive duration expected, got {timeout_s!r}')
        self.timeout_s = float(timeout_s)
        self.trips = 0
        self.reset()

    def reset(self) -> None:
        """Forget the last command (as at start or after deactivation); the trip count is kept."""
        self.last_command_time: float | None = None
        self.tripped = False

    def feed(self, t: float) -> WatchdogEvent:
        """Record a fresh command received at time ``t`` (s); RECOVERED when it ends a trip."""
        self.last_command_time = float(t)
        if self.tripped:
            self.tripped = False
            return WatchdogEvent.RECOVERED
        return WatchdogEvent.NONE

    def fresh(self, t: float) -> bool:
        """True when a command was received no longer than ``timeout_s`` (+1 ns of rounding) before ``t``."""
        return self.last_command_time is not None and t - self.last_command_time <= self.timeout_s + 1e-9

    def check(self, t: float) -> WatchdogEvent:
        """Update the state at time ``t`` (s); TRIPPED once when a received command goes stale."""
        if self.last_command_time is not None and not self.tripped and not self.fresh(t):
            self.tripped = True
            self.trips += 1
            return WatchdogEvent.TRIPPED
        return WatchdogEvent.NONE


@dataclass
class SafetyCounters:
    """What the safety layer did, for /diagnostics.

    ``clipped`` counts accepted commands whose torque exceeded the limit (each clipped where it is applied);
    ``travel_limited`` the outputs whose torque a travel limit cut.
    """

    accepted: int = 0
    dropped: dict[str, int] = field(default_factory=lambda: {s.name.lower(): 0 for s in CommandStatus
                                                               if s is not CommandStatus.ACCEPTED})
    clipped: int = 0
    travel_limited: int = 0

    @property
    def dropped_total(self) -> int:
        """All dropped commands."""
        return sum(self.dropped.values())


class SafetyLayer:
    """Validation, watchdog, torque clip and travel limits in the order a command meets them.

    Args:
        limits: the limits to enforce.
    """

    def __init__(self, limits: SafetyLimits) -> None:
        """No command yet: the output is zero torque."""
        self.limits = limits
        self.watchdog = CommandWatchdog(limits.command_timeout_s)
        self.counters = SafetyCounters()
        self._command = np.zeros(N_JOINTS)

    def reset(self) -> None:
        """Forget the held command (e.g. on deactivation); counters are kept."""
        self.watchdog.reset()
        self._command = np.zeros(N_JOINTS)

    def submit(self, data: Sequence[float], t: float) -> tuple[CommandCheck, WatchdogEvent]:
        """Take a command received at time ``t`` (s).

        Returns:
            The check (dropped commands change nothing but the counters) and the watchdog event.
        """
        check = validate_command(data)
        if not check.accepted:
            self.counters.dropped[check.status.name.lower()] += 1
            return check, WatchdogEvent.NONE
        self.counters.accepted += 1
        self._command = check.torque
        if not np.array_equal(clip_torque(check.torque, self.limits.torque_limit), check.torque):
            # counted per command: a newer command may replace it before the next output() applies it
            self.counters.clipped += 1
        return check, self.watchdog.feed(t)

    def output(self, t: float, position: ArrayLike) -> tuple[np.ndarray, WatchdogEvent]:
        """The torque to apply at time ``t`` (s) with the joints at ``position`` (rad).

        Returns:
            Torque [pan, tilt] (N·m; zero when no fresh command) and the watchdog event.
        """
        event = self.watchdog.check(t)
        if not self.watchdog.fresh(t):
            return np.zeros(N_JOINTS), event
        torque = clip_torque(self._command, self.limits.torque_limit)
        limited = apply_travel_limits(torque, position, self.limits.position_min, self.limits.position_max)
        if not np.array_equal(limited, torque):
            self.counters.travel_limited += 1
        return limited, event
