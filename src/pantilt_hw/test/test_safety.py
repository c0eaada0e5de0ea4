import math

import numpy as np
import pytest

from pantilt_hw.safety import (
    CommandStatus,
    CommandWatchdog,
    SafetyError,
    SafetyLayer,
    SafetyLimits,
    WatchdogEvent,
    apply_travel_limits,
    clip_torque,
    validate_command,
)

# Different limits per joint and per side, so a pan limit used for tilt (or max for min) shows.
LIMITS = SafetyLimits(torque_limit=(0.01, 0.0003), position_min=(-0.5, -0.2), position_max=(0.4, 0.3),
                      command_timeout_s=0.3)


@pytest.mark.parametrize('data, status', [
    ([0.0, 0.0], CommandStatus.ACCEPTED),
    ((1e-3, -2e-4), CommandStatus.ACCEPTED),
    ([1e300, -1e300], CommandStatus.ACCEPTED),     # finite: the clip handles it
    ([], CommandStatus.WRONG_LENGTH),
    ([0.0], CommandStatus.WRONG_LENGTH),
    ([0.0, 0.0, 0.0], CommandStatus.WRONG_LENGTH),
    ([math.nan, 0.0], CommandStatus.NON_FINITE),
    ([0.0, math.inf], CommandStatus.NON_FINITE),
    ([-math.inf, math.nan], CommandStatus.NON_FINITE),
])
def test_validate_command(data, status):
    check = validate_command(data)
    assert check.status is status
    assert check.accepted == (status is CommandStatus.ACCEPTED)
    if check.accepted:
        np.testing.assert_array_equal(check.torque, np.asarray(data, dtype=float))
    else:
        assert check.torque is None and check.reason


@pytest.mark.parametrize('torque, expected', [
    ((0.0, 0.0), (0.0, 0.0)),
    ((0.005, 0.0001), (0.005, 0.0001)),          # inside both limits
    ((0.02, 0.0), (0.01, 0.0)),                  # pan over its limit
    ((-0.02, 0.0), (-0.01, 0.0)),
    ((0.0, 0.001), (0.0, 0.0003)),               # tilt over its (much smaller) limit
    ((0.0, -0.001), (0.0, -0.0003)),
    ((0.0005, 0.0), (0.0005, 0.0)),              # over the tilt limit but on pan: untouched
    ((0.0, 0.005), (0.0, 0.0003)),               # under the pan limit but on tilt: clipped
])
def test_clip_torque_per_joint(torque, expected):
    np.testing.assert_array_equal(clip_torque(torque, LIMITS.torque_limit), expected)


@pytest.mark.parametrize('position, torque, expected', [
    ((0.0, 0.0), (1.0, -1.0), (1.0, -1.0)),      # inside the range
    ((0.4, 0.0), (1.0, 1.0), (0.0, 1.0)),        # pan at its max, pushing out
    ((0.45, 0.0), (-1.0, 1.0), (-1.0, 1.0)),     # pan past its max, pulling back: kept
    ((-0.5, 0.0), (-1.0, -1.0), (0.0, -1.0)),    # pan at its min, pushing out
    ((-0.5, 0.0), (1.0, -1.0), (1.0, -1.0)),
    ((0.0, 0.3), (1.0, 1.0), (1.0, 0.0)),        # tilt at its max
    ((0.0, -0.2), (-1.0, -1.0), (-1.0, 0.0)),    # tilt at its min
    ((0.35, 0.35), (1.0, 1.0), (1.0, 0.0)),      # 0.35 is past tilt's max but not pan's
    ((-0.3, -0.3), (-1.0, -1.0), (-1.0, 0.0)),   # -0.3 is past tilt's min but not pan's
    ((0.4, -0.2), (1.0, -1.0), (0.0, 0.0)),      # both limited
])
def test_travel_limits_per_joint_and_side(position, torque, expected):
    out = apply_travel_limits(torque, position, LIMITS.position_min, LIMITS.position_max)
    np.testing.assert_array_equal(out, expected)


@pytest.mark.parametrize('kwargs, field', [
    (dict(torque_limit=(0.0, 1.0)), 'torque_limit'),
    (dict(torque_limit=(1.0, -1.0)), 'torque_limit'),
    (dict(torque_limit=(1.0,)), 'torque_limit'),
    (dict(torque_limit=(1.0, math.nan)), 'torque_limit'),
    (dict(torque_limit='ab'), 'torque_limit'),
    (dict(torque_limit=(1.0, 1.0), position_min=(0.5, -1.0), position_max=(0.5, 1.0)), 'position_min'),
    (dict(torque_limit=(1.0, 1.0), position_min=(-1.0, 1.0), position_max=(1.0, 0.0)), 'position_min'),
    (dict(torque_limit=(1.0, 1.0), position_max=(math.inf, 1.0)), 'position_max'),
    (dict(torque_limit=(1.0, 1.0), command_timeout_s=0.0), 'command_timeout_s'),
    (dict(torque_limit=(1.0, 1.0), command_timeout_s=math.nan), 'command_timeout_s'),
])
def test_invalid_limits_are_refused(kwargs, field):
    with pytest.raises(SafetyError, match=field):
        SafetyLimits(**kwargs)


def test_limit_error_names_the_joint():
    with pytest.raises(SafetyError, match='tilt'):
        SafetyLimits(torque_limit=(1.0, 1.0), position_min=(-1.0, 1.0), position_max=(1.0, 0.0))


def test_watchdog_trips_once_and_recovers():
    dog = CommandWatchdog(0.3)
    assert dog.check(10.0) is WatchdogEvent.NONE and not dog.fresh(10.0)   # nothing received: no trip
    assert dog.feed(1.0) is WatchdogEvent.NONE
    assert dog.check(1.3) is WatchdogEvent.NONE and dog.fresh(1.3)         # exactly the timeout: fresh
    assert dog.check(1.31) is WatchdogEvent.TRIPPED and dog.tripped
    assert dog.check(5.0) is WatchdogEvent.NONE and dog.trips == 1         # one event per trip
    assert dog.feed(5.0) is WatchdogEvent.RECOVERED and not dog.tripped
    assert dog.check(5.2) is WatchdogEvent.NONE
    assert dog.check(5.4) is WatchdogEvent.TRIPPED and dog.trips == 2
    dog.reset()
    assert dog.check(100.0) is WatchdogEvent.NONE and dog.trips == 2


@pytest.mark.parametrize('timeout', [0.0, -1.0, math.inf, math.nan])
def test_watchdog_refuses_bad_timeouts(timeout):
    with pytest.raises(SafetyError, match='command_timeout_s'):
        CommandWatchdog(timeout)


def test_safety_layer_sequence():
    layer = SafetyLayer(LIMITS)
    torque, _ = layer.output(0.0, (0.0, 0.0))
    np.testing.assert_array_equal(torque, (0.0, 0.0))                      # no command yet
    check, _ = layer.submit([0.02, -1e-4], 0.0)
    assert check.accepted
    assert layer.counters.clipped == 1                                     # counted as it comes in
    torque, event = layer.output(0.1, (0.0, 0.0))
    np.testing.assert_array_equal(torque, (0.01, -1e-4))                   # pan clipped
    assert layer.counters.clipped == 1 and event is WatchdogEvent.NONE     # once per command, not per step
    torque, _ = layer.output(0.1, (0.4, 0.0))
    np.testing.assert_array_equal(torque, (0.0, -1e-4))                    # pan at its max
    assert layer.counters.travel_limited == 1
    check, _ = layer.submit([math.nan, 0.0], 0.2)
    assert not check.accepted
    check, _ = layer.submit([1.0], 0.2)
    assert not check.accepted
    assert layer.counters.dropped == {'wrong_length': 1, 'non_finite': 1}
    assert layer.counters.dropped_total == 2 and layer.counters.accepted == 1
    torque, event = layer.output(0.31, (0.0, 0.0))                        # dropped commands do not feed
    np.testing.assert_array_equal(torque, (0.0, 0.0))
    assert event is WatchdogEvent.TRIPPED
    _, event = layer.submit([1e-3, 0.0], 0.5)
    assert event is WatchdogEvent.RECOVERED
    torque, _ = layer.output(0.5, (0.0, 0.0))
    np.testing.assert_array_equal(torque, (1e-3, 0.0))
    layer.reset()
    torque, _ = layer.output(0.5, (0.0, 0.0))
    np.testing.assert_array_equal(torque, (0.0, 0.0))


def test_an_over_limit_command_replaced_before_it_is_applied_is_still_counted():
    """The fault suite's race: a ±1e300 command followed within one integration step by a normal one."""
    layer = SafetyLayer(LIMITS)
    layer.submit([1e300, 0.0], 0.0)
    layer.submit([0.001, 0.0], 0.0005)
    torque, _ = layer.output(0.001, (0.0, 0.0))
    np.testing.assert_array_equal(torque, (0.001, 0.0))
    assert layer.counters.clipped == 1
