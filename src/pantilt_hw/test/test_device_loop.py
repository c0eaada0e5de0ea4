import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pantilt_hw.device_loop import DeviceLoop
from pantilt_hw.drivers import DriverError, DriverState
from pantilt_hw.safety import SafetyLayer, SafetyLimits
from pantilt_hw.torque_dither import TorqueGrid

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_driver import GUARD_S, FakeDriver


class Outputs:
    def __init__(self):
        self.changed = threading.Condition()
        self.samples = []

    def joint_state(self, stamp, sample):
        with self.changed:
            self.samples.append((stamp, sample))
            self.changed.notify_all()

    def wait_for(self, n):
        with self.changed:
            assert self.changed.wait_for(lambda: len(self.samples) >= n, GUARD_S)


class Log:
    def __init__(self):
        self.lines = []

    def info(self, message):
        self.lines.append(('info', message))

    def warning(self, message):
        self.lines.append(('warning', message))

    def error(self, message):
        self.lines.append(('error', message))


@pytest.fixture
def rig():
    """A fake driver in a device loop at 500 Hz; the loop is stopped after the test."""
    driver = FakeDriver()
    outputs = Outputs()
    log = Log()
    safety = SafetyLayer(SafetyLimits(torque_limit=(0.5, 0.5), command_timeout_s=60.0))
    loop = DeviceLoop(driver, safety, 500.0, outputs, log)
    loop.RECOVER_PERIOD_S = 0.02
    yield driver, loop, outputs, log
    loop.stop()


def nonzero(torques):
    return [t for t in torques if t != (0.0, 0.0)]


def test_one_thread_opens_drives_and_closes_the_driver(rig):
    driver, loop, outputs, _ = rig
    loop.start()
    outputs.wait_for(5)
    assert driver.torques == []                                   # not active: nothing written
    stamp, sample = outputs.samples[-1]
    assert stamp == round(sample.stamp_s * 1e9)                   # the sample's own instant, wall clock
    loop.enable()
    check, _ = loop.submit([2.0, -0.25])
    assert check.accepted
    assert driver.wait_for(lambda: (0.5, -0.25) in driver.torques)     # clipped to the torque limit
    loop.disable()
    names = driver.names()
    last_write = len(names) - 1 - names[::-1].index('write_torque')
    assert driver.torques[-1] == (0.0, 0.0) and names[last_write + 1] == 'disable'
    n = len(driver.torques)
    loop.submit([0.1, 0.1])                                       # inactive: dropped
    outputs.wait_for(len(outputs.samples) + 5)
    assert len(driver.torques) == n and loop.safety.counters.dropped['inactive'] == 1
    loop.stop()
    assert driver.names()[-1] == 'close' and driver.state is DriverState.CLOSED
    owners = driver.threads()
    assert len(owners) == 1 and threading.get_ident() not in owners


def test_stop_while_driving_zeroes_the_torque_then_disables_then_closes(rig):
    driver, loop, _, _ = rig
    loop.start()
    loop.enable()
    loop.submit([0.1, 0.2])
    assert driver.wait_for(lambda: (0.1, 0.2) in driver.torques)
    loop.stop()
    names = [name for name in driver.names() if name != 'read_state']
    assert driver.torques[-1] == (0.0, 0.0)
    assert names[-3:] == ['write_torque', 'disable', 'close']
    assert not loop.active and loop._thread is None


@pytest.mark.parametrize('how', ['raises', 'latched by the driver'])
def test_a_fault_turns_the_torque_off_and_only_a_new_enable_drives_again(rig, how):
    driver, loop, outputs, log = rig
    loop.start()
    loop.enable()
    loop.submit([0.1, 0.1])
    assert driver.wait_for(lambda: (0.1, 0.1) in driver.torques)
    if how == 'raises':
        driver.read_error = 'bus: 3 consecutive time-outs'
    else:
        driver.latch_on_read = 'bus: 3 consecutive time-outs'
    assert driver.wait_for(lambda: driver.state is DriverState.FAULT)
    assert driver.wait_for(lambda: driver.recover_calls >= 3)     # about once per RECOVER_PERIOD_S
    assert driver.torques[-1] == (0.0, 0.0) and not loop.active
    assert loop.fault == 'bus: 3 consecutive time-outs'
    assert any(level == 'error' and 'bus: 3 consecutive time-outs' in text for level, text in log.lines)
    with pytest.raises(DriverError, match='time-outs'):           # the fault persists: refused, the reason
        loop.enable()
    after = len(driver.torques)
    driver.read_error = None
    driver.recover_result = True
    assert driver.wait_for(lambda: driver.state is DriverState.OPEN)
    n = len(outputs.samples)
    outputs.wait_for(n + 5)                                       # samples flow again
    assert loop.fault is None and 'recovered' in loop.warning()
    assert nonzero(driver.torques[after:]) == []                  # but nothing drives before an enable
    loop.enable()
    assert loop.warning() is None
    loop.submit([0.2, 0.0])
    assert driver.wait_for(lambda: (0.2, 0.0) in driver.torques)


def test_an_open_failure_fails_start_with_the_reason_and_leaves_no_thread(rig):
    driver, loop, _, _ = rig
    driver.open_error = 'no servo with ID 2 at 1000000 baud on /dev/ttyUSB0'
    with pytest.raises(DriverError, match='ID 2'):
        loop.start()
    assert loop._thread is None and driver.state is DriverState.CLOSED


def test_a_request_the_thread_cannot_serve_in_time_is_never_carried_out(rig):
    driver, loop, outputs, _ = rig
    loop.request_timeout_s = 0.05
    loop.start()
    stuck = threading.Event()
    driver.block['read_state'] = stuck                            # the owner thread hangs in a read
    assert driver.wait_for(lambda: 'waiting in read_state' in driver.names())
    with pytest.raises(DriverError, match='no answer'):
        loop.enable()
    stuck.set()
    del driver.block['read_state']
    n = len(outputs.samples)
    outputs.wait_for(n + 5)
    assert 'enable' not in driver.names() and not loop.active


def test_an_enable_that_completes_after_its_caller_gave_up_is_undone(rig):
    driver, loop, _, log = rig
    loop.request_timeout_s = 0.05
    loop.start()
    slow = threading.Event()
    driver.block['enable'] = slow
    with pytest.raises(DriverError, match='undone when it completes'):
        loop.enable()
    slow.set()
    def undone():
        names = driver.names()
        return 'enable' in names and 'disable' in names[names.index('enable'):]

    assert driver.wait_for(undone)
    assert not driver.enabled and not loop.active
    assert any('undone' in text for _, text in log.lines)


def test_the_watchdog_zeroes_a_stale_command(rig):
    driver, loop, _, log = rig
    loop.apply_live(SafetyLimits(torque_limit=(0.5, 0.5), command_timeout_s=0.02), None)
    loop.start()
    loop.enable()
    loop.submit([0.1, 0.1])
    assert driver.wait_for(lambda: (0.1, 0.1) in driver.torques)
    assert driver.wait_for(lambda: driver.torques[-1] == (0.0, 0.0))
    assert loop.safety.watchdog.trips == 1
    assert any('watchdog' in text for level, text in log.lines if level == 'warning')


def test_diagnostics_name_the_state_and_count(rig):
    _, loop, outputs, _ = rig
    loop.start()
    outputs.wait_for(3)
    values = loop.diagnostics()
    assert values['driver_state'] == 'open' and values['joint_state_rate_hz'] == 500.0
    assert values['joint_states_published'] >= 3 and values['faults'] == 0
    assert np.isnan(values['joint_state_rate_hz_measured'])           # no period measured yet
    outputs.wait_for(len(outputs.samples) + 3)
    assert loop.diagnostics()['joint_state_rate_hz_measured'] > 0.0


def test_the_rate_must_be_positive():
    with pytest.raises(ValueError, match='rate_hz'):
        DeviceLoop(FakeDriver(), SafetyLayer(SafetyLimits(torque_limit=(1.0, 1.0))), 0.0, Outputs(), Log())


def test_a_command_between_two_cycles_is_written_at_once_not_a_cycle_later():
    driver = FakeDriver()
    outputs = Outputs()
    safety = SafetyLayer(SafetyLimits(torque_limit=(0.5, 0.5), command_timeout_s=60.0))
    loop = DeviceLoop(driver, safety, 1.0, outputs, Log())      # 1 Hz: the next cycle is a second away
    try:
        loop.start()
        loop.enable()
        outputs.wait_for(1)
        cycles = driver.reads
        check, _ = loop.submit([0.2, -0.1])
        assert check.accepted
        assert driver.wait_for(lambda: (0.2, -0.1) in driver.torques, 0.5)
        assert driver.reads == cycles                                # written without waiting for a cycle
        assert loop.diagnostics()['commands_written_at_once'] == 1
        loop.disable()
        check, _ = loop.submit([0.3, 0.3])
        assert check is None                                         # inactive: dropped, nothing written
        assert driver.torques[-1] == (0.0, 0.0)
    finally:
        loop.stop()


class GridDriver(FakeDriver):
    """A fake whose amplifiers take whole codes of 10 mN·m; each write recorded with its wall time."""

    def __init__(self):
        super().__init__()
        self.writes = []

    @property
    def torque_grid(self):
        return TorqueGrid(lsb_nm=(0.01, 0.01), code_min=(-100, -100), code_max=(100, 100))

    def _do_write_torque(self, torque):
        self.writes.append((time.time(), tuple(float(v) for v in torque)))
        super()._do_write_torque(torque)


@pytest.mark.parametrize('dither', [True, False])
def test_torque_dither_writes_codes_that_average_to_the_command_within_the_limit(dither):
    driver = GridDriver()
    outputs = Outputs()
    safety = SafetyLayer(SafetyLimits(torque_limit=(0.5, 0.055), command_timeout_s=60.0))
    loop = DeviceLoop(driver, safety, 500.0, outputs, Log(), torque_dither=dither)
    try:
        loop.start()
        loop.enable()
        check, _ = loop.submit([0.1234, -0.07])          # pitch beyond the 0.055 N·m limit
        assert check.accepted
        start = len(driver.writes)
        outputs.wait_for(len(outputs.samples) + 300)
        writes = driver.writes[start:]
        times = np.array([t for t, _ in writes])
        torques = np.array([w for _, w in writes])
        spans = np.diff(np.r_[times, time.time()])
        mean = (torques * spans[:, None]).sum(axis=0) / spans.sum()
        if dither:
            # after the first writes (which pay back how late the step from code 0 left: written()),
            # the two codes around the command
            assert set(np.round(torques[10:, 0] / 0.01).astype(int)) == {12, 13}
            assert mean[0] == pytest.approx(0.1234, abs=1e-3)          # 10 % of a code
            assert torques[:, 1].min() >= -0.055                       # never beyond the limit: 0.05
            assert loop.diagnostics()['torque_dither'] == 'on, [10, 10] mN·m per code'
        else:
            assert set(torques[:, 0]) == {0.1234}                      # as commanded: the driver rounds
            assert loop.diagnostics()['torque_dither'] == 'off'
        loop.submit([0.0, 0.0])
        assert driver.wait_for(lambda: driver.torques[-1] == (0.0, 0.0))
        outputs.wait_for(len(outputs.samples) + 5)
        assert driver.torques[-1] == (0.0, 0.0)                        # zero stays zero, no residue paid
    finally:
        loop.stop()


class SlowWriteDriver(FakeDriver):
    """A fake whose every write takes 3 ms to leave (a slow adapter, a preempted thread)."""

    def _do_write_torque(self, torque):
        time.sleep(0.003)
        super()._do_write_torque(torque)


def _spread(text):
    return [float(v) for v in text.split(' / ')]


def test_diagnostics_say_how_late_cycles_start_and_how_long_writes_take_to_leave():
    outputs = Outputs()
    safety = SafetyLayer(SafetyLimits(torque_limit=(0.5, 0.5), command_timeout_s=60.0))
    loop = DeviceLoop(SlowWriteDriver(), safety, 100.0, outputs, Log())
    try:
        assert loop.diagnostics()['write_delay_ms'] == 'n/a'
        loop.start()
        loop.enable()
        loop.submit([0.1, 0.0])
        outputs.wait_for(len(outputs.samples) + 30)
        diag = loop.diagnostics()
        median, p99, worst = _spread(diag['write_delay_ms'])
        assert 3.0 <= median <= p99 <= worst                    # the sleep of every write, at least
        late = _spread(diag['cycle_late_ms'])
        assert 0.0 <= late[0] <= late[1] <= late[2]
    finally:
        loop.stop()
