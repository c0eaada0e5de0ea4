"""System test: a graph run that also records a bag (what ``make demo`` does) scores the whole run.

The runner's recorder and its bag recorder share one executor in the runner process while the four nodes run
under SCHED_FIFO. On the default scheduler the recorder fell seconds of sim time behind the graph, the run
stopped at the end of ``/clock`` and the scores were taken over a truncated record (``docs/latency.md``
§ 15). Here the demo scenario runs through the graph with a bag: the record and the bag's ground truth must
reach the end of the run, and the scores must agree with the in-process run within 1 dB.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pantilt_tools.bags import read_raw
from pantilt_tools.experiment.graph import run_graph
from pantilt_tools.experiment.runner import run_in_process
from pantilt_tools.experiment.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'scenarios'

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def test_a_graph_run_with_a_bag_records_and_scores_the_whole_run(tmp_path: Path) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    scenario = load_scenario(SCENARIOS / 'demo.yaml')
    total = scenario.phases.total_s
    graph = run_graph(scenario, bag_dir=tmp_path / 'bag')
    assert not graph.score.diverged
    assert graph.score.end_s >= total - 0.05
    stamps = []
    for _, _, _, data in read_raw(tmp_path / 'bag', ['/sim/ground_truth']):
        stamp = deserialize_message(data, JointState).header.stamp
        stamps.append(stamp.sec + stamp.nanosec * 1e-9)
    stamps = np.sort(np.asarray(stamps))
    assert stamps[-1] >= total - 0.05
    assert np.diff(stamps).max() < 0.05   # no stretch of the run missing (ground truth at 100 Hz)
    in_process = run_in_process(scenario)
    # on a mismatch, say what the nodes counted (a flake of 38.4 against 52.2 dB once in CI, 2026-12-18)
    counters = {node: {k: v for k, v in values.items() if any(w in k for w in ('late', 'missed', 'lockstep',
                                                                               'stale', 'dropped', 'lost'))}
                for node, values in graph.diagnostics.items()}
    for name, axis in in_process.score.axes.items():
        if axis.excited:
            assert graph.score.axes[name].attenuation_db == pytest.approx(axis.attenuation_db, abs=1.0), (
                f'{name}: the nodes counted {counters}')
