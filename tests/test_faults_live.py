"""Graph test: the short fault cases of ``pantilt faults`` against the live closed loop (issue 15).

One live loop (sim backend on the wall clock, four node processes over DDS, control on after an 8-s
control-off baseline) for the module; in turn: the tracker SIGKILLed (the controller's safe output within
``input_timeout_s``), the controller SIGKILLed (the hardware's zero torque within ``command_timeout_s`` +
one integration step), the disturbance SIGKILLed (the hardware reports the base motion lost), malformed
messages on every topic the nodes read (each drop counted on /diagnostics, no node dies), the recorder on
a full filesystem (a clear error, what was written readable). The loop is let lock again (``settle``)
before the malformed input and before each kill but the first. Each killed node is restarted and the loop
must run again; re-lock times (30 dB) are the full suite's (``pantilt faults``), not measured here.
"""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.graph

pytest.importorskip('rclpy')

from pantilt_tools.faults import cases  # noqa: E402
from pantilt_tools.faults.session import LoopSession  # noqa: E402
from pantilt_tools.launch import LaunchError, resolve_executable  # noqa: E402

#: The attenuation the loop is let back to between two faults, dB (``settle``).
SETTLED_DB = 20.0
EXECUTABLES = [('pantilt_hw', 'hardware'), ('pantilt_vision', 'tracker'), ('pantilt_control', 'controller'),
               ('stewart_disturbance', 'disturbance')]


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    missing = []
    for package, executable in EXECUTABLES:
        try:
            resolve_executable(package, executable)
        except LaunchError:
            missing.append(f'{package}/{executable}')
    if missing:
        pytest.skip(f'not installed yet: {", ".join(missing)}')
    loop = LoopSession(tmp_path_factory.mktemp('faults'))
    with loop:
        settle(loop, loop.control_on_t, 60.0)
        yield loop
    for name in ('hardware', 'tracker', 'controller', 'disturbance'):
        assert not loop.graph.alive(name), f'{name} still running after the session'


def settle(session: LoopSession, since: float, timeout_s: float) -> None:
    """Let the loop lock again (20 dB over 2 s, not asserted) before the next fault is injected.

    Injected right after switch-on or a restart, the cases failed in 7 of 12 runs on 2026-12-25 (with and
    without the warm start, on either Fast DDS profile), the controller in target_lost in every later case
    (in the two runs whose messages were read). Likely: the torque cut with the joint at the transient's
    rate lets it coast (viscous friction 0.5 /s) until the target leaves the image, and the ASC, which puts
    out zero torque while it is lost, never finds it again. The full suite waits for each re-lock and did
    not show it in four runs.
    """
    session.wait_relock(since, SETTLED_DB, timeout_s, window_s=2.0)


def _passed(result) -> None:
    assert result.passed, f'{result.name}: {result.failures}, crashes {result.crashes}, {result.details}'


def test_malformed_input_on_every_topic_the_nodes_read_is_dropped_and_counted(session):
    results = cases.malformed(session)
    assert {r.name.split(' ', 1)[1] for r in results} == {
        '/camera/image_raw', '/camera/camera_info', '/stewart/base_motion', '/pantilt/effort_command',
        '/control/processed', '/pantilt/joint_states', '/vision/target_angles', '/vision/target_found'}
    for result in results:
        _passed(result)
        assert result.details['counted'] >= result.details['sent']


def test_a_killed_tracker_puts_the_controller_in_its_safe_output_within_its_input_timeout(session):
    result = cases.kill_tracker(session, relock=False)
    _passed(result)
    assert result.safe_s <= cases.INPUT_TIMEOUT_S + cases.JOINT_STATE_PERIOD_S + cases.DELIVERY_SLACK_S
    assert result.recover_s is not None


def test_a_killed_controller_has_the_hardware_zero_its_torque_within_its_command_timeout(session):
    settle(session, time.time(), 25.0)
    result = cases.kill_controller(session, relock=False)
    _passed(result)
    assert result.safe_s <= cases.COMMAND_TIMEOUT_S + cases.INTEGRATION_STEP_S + 1e-6   # in sim time
    assert result.details['effort_below_1pct_s'] is not None   # the actuator's lag: 4.6 time constants


def test_a_killed_disturbance_is_reported_lost_by_the_hardware_and_nothing_else_goes_down(session):
    settle(session, time.time(), 25.0)
    result = cases.kill_disturbance(session, relock=False)
    _passed(result)
    assert 'base motion lost' in result.details['reports']['hardware']


# failed in 2 of 2 full-suite runs (no images recorded: the recorder's reliable subscription beside the
# probe's publisher never matched the camera, fixed in bags/recording.py); in make test-long for the budget
@pytest.mark.long
def test_a_full_filesystem_stops_the_recorder_with_one_clear_error_and_keeps_what_was_written(session):
    results = [r for r in cases.disk_full(session, variants=('tmpfs',))
               if not r.injected.startswith('skipped')]
    if not results:
        pytest.skip('mount -t tmpfs not permitted here (pantilt faults runs the file-size-limit variant)')
    for result in results:
        _passed(result)
        assert 'No space left on device' in result.details['error']
        assert result.details['readable_messages'] > 0
