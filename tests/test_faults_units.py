"""Unit tests of the fault suite's ROS-free parts: metrics, the report's sections, the malformed payloads,
the launch script's ``--respawn``, and the readers' refusals the payloads are built to provoke."""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from pantilt_tools.faults import inputs, metrics, report
from pantilt_tools.faults.result import CaseResult

ROOT = Path(__file__).resolve().parents[1]


def test_rms_and_attenuation_of_known_signals():
    t = np.arange(0.0, 4.0, 0.01)
    assert metrics.rms(0.02 * np.sin(2 * math.pi * 0.5 * t)) == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)
    assert metrics.attenuation_db(1.0, 0.01) == pytest.approx(40.0)
    assert metrics.attenuation_db(1.0, 0.0) == math.inf
    for bad in ([], [math.nan]):
        with pytest.raises(metrics.FaultMetricError):
            metrics.rms(bad)
    with pytest.raises(metrics.FaultMetricError):
        metrics.attenuation_db(0.0, 1.0)


def _step_signal() -> tuple[np.ndarray, np.ndarray]:
    """0.5 Hz sine of amplitude 1 until t = 10 s, then 0.01 (40 dB down), 100 Hz."""
    t = np.arange(0.0, 30.0, 0.01)
    amplitude = np.where(t < 10.0, 1.0, 0.01)
    return t, amplitude * np.sin(2 * math.pi * 0.5 * t)


def test_window_attenuations_and_the_relock_time_of_a_step_in_amplitude():
    t, e = _step_signal()
    off = 1.0 / math.sqrt(2)
    windows = dict(metrics.window_attenuations(t, e, off, 0.0, 30.0, 4.0))
    assert windows[4.0] == pytest.approx(0.0, abs=0.05)
    assert windows[16.0] == pytest.approx(40.0, abs=0.05)
    # the first 4-s window wholly after the step ends at 14 s: 4 s after it
    assert metrics.relock_time(t, e, off, 10.0, 30.0, 30.0, 4.0) == pytest.approx(4.0, abs=0.02)
    assert metrics.relock_time(t, e, off, 0.0, 30.0, 50.0, 4.0) is None
    with pytest.raises(metrics.FaultMetricError):
        metrics.window_attenuations(t, e, off, 0.0, 30.0, 0.0)


def test_stamp_gaps_count_the_missing_frames():
    stamps = [0.0, 0.1, 0.2, 0.5, 0.6, 0.9]    # 0.3 and 0.4 missing, then 0.7 and 0.8
    assert metrics.stamp_gaps(stamps, 0.1) == 4
    assert metrics.stamp_gaps([0.0, 0.1, 0.2], 0.1) == 0
    assert metrics.stamp_gaps([1.0], 0.1) == 0


def test_rss_is_read_from_proc_status_and_its_growth_fitted_after_the_warmup():
    assert metrics.rss_bytes('Name:\tpython\nVmRSS:\t  102400 kB\nVmSwap:\t0 kB\n') == 102400 * 1024
    with pytest.raises(metrics.FaultMetricError):
        metrics.rss_bytes('Name:\tzombie\n')
    own = metrics.rss_bytes(Path('/proc/self/status').read_text())
    assert own > 10 * 2**20
    # 1 MB/min after a start-up jump in the first minute: +30 MB per 30 min
    samples = [metrics.RssSample(t, int(100e6 + (50e6 if t < 60 else 0) + 1e6 * t / 60.0))
               for t in range(0, 600, 10)]
    growth, trend = metrics.rss_growth(samples, warmup_s=60.0)
    assert trend == pytest.approx(30e6, rel=1e-6)
    assert growth == pytest.approx(1e6 * (590 - 60) / 60.0, rel=1e-6)
    with pytest.raises(metrics.FaultMetricError):
        metrics.rss_growth(samples[:3], warmup_s=60.0)


def test_log_times_read_rclpy_console_lines():
    text = ('[hardware] noise\n'
            '[WARN] [1797608584.931956007] [hardware]: watchdog: no command for 0.3 s, torque set to zero\n'
            '[INFO] [1797608585.000000000] [hardware]: active: motors enabled\n')
    assert metrics.log_times(text, 'watchdog: no command') == [pytest.approx(1797608584.931956007)]
    assert metrics.log_times(text, 'nothing like it') == []


def test_a_section_is_replaced_between_its_markers_and_the_rest_of_the_file_kept(tmp_path):
    doc = tmp_path / 'reliability.md'
    report.write_section(doc, 'faults', 'first table')
    text = doc.read_text()
    assert text.startswith('# Reliability') and 'first table' in text
    doc.write_text(text + '\n## Two hosts and lossy links\n\nsomeone else\'s text\n')
    report.write_section(doc, 'faults', 'second table')
    report.write_section(doc, 'soak', 'soak figures')
    text = doc.read_text()
    assert 'first table' not in text and 'second table' in text and 'soak figures' in text
    assert text.count('<!-- pantilt:faults:begin -->') == 1
    assert "someone else's text" in text


def test_the_table_gives_every_case_its_times_and_verdict():
    ok = CaseResult('kill-tracker', 'SIGKILL', safe_s=0.505, recover_s=12.0, lost='frames')
    bad = CaseResult('kill-controller', 'SIGKILL', safe_s=None, recover_s=None, crashes=['hardware (x)'])
    bad.check(False, 'no zero torque')
    table = report.format_table([ok, bad])
    assert '| kill-tracker | SIGKILL | 0.505 s | 12.0 s | frames | 0 | pass |' in table
    assert 'never' in table and 'FAIL: no zero torque' in table
    assert '2 cases, 1 crashes (target 0), failed: kill-controller.' in table
    assert ok.passed and not bad.passed


def test_every_batch_of_malformed_input_has_a_counter_and_deterministic_payloads():
    batches = inputs.batches()
    assert len({b.topic for b in batches}) == 8
    for batch in batches:
        first, again = batch.payloads(1.0e9), batch.payloads(1.0e9)
        assert first == again and len(first) == batch.expected > 0 and batch.counters
        assert all(isinstance(p, bytes) for p in first)
    assert all(len(p) <= 12 for p in inputs.clock_payloads())


def test_every_bad_image_is_refused_by_the_trackers_reader():
    from pantilt_runtime import cdr
    from pantilt_vision.centroid import ImageFormatError, image_view

    batch = next(b for b in inputs.batches() if b.topic == '/camera/image_raw')
    for payload in batch.payloads(1.0e9):
        with pytest.raises((cdr.CdrError, ImageFormatError)):
            msg = cdr.read_image(payload)
            image_view(msg.data, msg.height, msg.width, msg.encoding, msg.step, msg.is_bigendian, 8)


def test_huge_base_rates_and_accelerations_are_refused_with_a_reason():
    pytest.importorskip('rclpy')
    from pantilt_hw.base_motion import trajectory_samples

    assert len(trajectory_samples(inputs._trajectory(1.0, rate=0.1, accel=0.5))) == 1
    for kwargs in ({'rate': 1e300}, {'accel': 1e300}, {'rate': math.nan}):
        with pytest.raises(ValueError, match='base rate'):
            trajectory_samples(inputs._trajectory(1.0, **kwargs))


def _script_args(**overrides) -> argparse.Namespace:
    values = dict(sim_time=False, lockstep=False, thread_priority=0, hardware_params=[], tracker_params=[],
                  controller=None, controller_preset=[], controller_params=[], compose=False, respawn=False,
                  no_disturbance=False, preset=[], disturbance_params=[], foxglove=None,
                  controller_state=None)
    values.update(overrides)
    return argparse.Namespace(**values)


@pytest.mark.parametrize('compose', [False, True])
def test_respawn_makes_the_tracker_and_the_controller_respawn_and_keeps_the_rest_required(compose):
    path = ROOT / 'ros2_ws' / 'launch' / 'sim_closed_loop.py'
    spec = importlib.util.spec_from_file_location('sim_closed_loop', path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    plain = script.build_nodes(_script_args(compose=compose))
    nodes = script.build_nodes(_script_args(compose=compose, respawn=True))
    assert [n.label for n in nodes] == [n.label for n in plain]
    assert all(n.required and not n.respawn for n in plain)
    middle = nodes[1:-1]
    assert len(middle) == (1 if compose else 2)
    assert all(n.respawn and not n.required and n.respawn_delay_s == script.RESPAWN_DELAY_S for n in middle)
    assert nodes[0].label == 'hardware' and nodes[0].required
    assert nodes[-1].label == 'disturbance' and nodes[-1].required


def _state_file(node) -> str | None:
    args = list(node.ros_arguments)
    found = [b for a, b in itertools.pairwise(args) if a == '-p' and b.startswith('state_file:=')]
    return found[0].split(':=', 1)[1] if found else None


def test_a_respawned_controller_goes_on_from_a_state_file_in_a_private_folder(tmp_path):
    path = ROOT / 'ros2_ws' / 'launch' / 'sim_closed_loop.py'
    spec = importlib.util.spec_from_file_location('sim_closed_loop', path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    controller = {n.label: n for n in script.build_nodes(_script_args(respawn=True))}['controller']
    state = Path(_state_file(controller))
    assert state.name == 'controller_state.pkl' and state.parent.is_dir()
    assert state.parent.stat().st_mode & 0o777 == 0o700        # a pickle: nobody else may write there
    plain = {n.label: n for n in script.build_nodes(_script_args())}['controller']
    assert _state_file(plain) is None                           # off unless asked for
    mine = tmp_path / 'mine.pkl'
    chosen = {n.label: n for n in script.build_nodes(_script_args(controller_state=mine))}['controller']
    assert _state_file(chosen) == str(mine)


def test_the_base_motion_buffer_refuses_samples_far_ahead_of_a_simulation_behind_the_stamps():
    from pantilt_hw.base_motion import BaseMotionBuffer

    buffer = BaseMotionBuffer(max_ahead_s=10.0)
    buffer.add(100.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))    # before any query: taken
    buffer.sample(1.0)
    buffer.add(10.5, (0.01, 0.0), (0.0, 0.0), (0.0, 0.0))
    with pytest.raises(ValueError, match='ahead of the simulation'):
        buffer.add(11.5, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    # a simulation 20 % behind 100 Hz messages of 26 points keeps at most 10 s of them, not all
    buffer = BaseMotionBuffer()
    kept = []
    for k in range(3000):
        stamp = k * 0.01
        try:
            for j in range(26):
                buffer.add(stamp + 0.01 * j + 1e-4 * (k % 7), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        except ValueError:
            pass
        buffer.sample(0.8 * stamp)
        kept.append(len(buffer._times))
    assert max(kept) <= 26 * 100 * 11


def test_a_negative_clock_is_refused_and_counted_by_the_executor_not_fatal():
    rclpy = pytest.importorskip('rclpy')
    from pantilt_runtime.executor import LowLatencyExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from pantilt_runtime import cdr

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=101)
    try:
        node = rclpy.create_node('clock_refusal', context=context, parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        publisher = node.create_publisher(Clock, '/clock', 10)
        executor = LowLatencyExecutor(context=context)
        executor.add_node(node)
        for i in range(10):   # rclpy's time source raised ValueError for a negative time: the node died
            publisher.publish(cdr.clock(-5, 0) if i % 2 else cdr.clock(10 + i, 0))
            executor.spin_once(timeout_sec=0.5)
        assert executor.clock_refused == 5
        assert node.get_clock().now().nanoseconds == 18 * 10**9     # the last valid one
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
