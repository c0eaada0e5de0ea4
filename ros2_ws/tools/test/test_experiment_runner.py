"""In-process runner, tables and the pantilt command on short scenarios (render off: fast)."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import pytest
import yaml

from pantilt_tools import cli
from pantilt_tools.experiment.cases import paper_cases
from pantilt_tools.experiment.recording import write_run_bag
from pantilt_tools.experiment.runner import format_result, run_in_process
from pantilt_tools.experiment.scenario import scenario_from_mapping
from pantilt_tools.experiment.tables import Job, markdown_report, run_tables

SHORT = {
    'name': 'short',
    'seed': 3,
    'phases': {'off_s': 8.0, 'on_s': 24.0, 'window_s': 6.0},
    'disturbance': {'yaw': [{'amplitude_deg': 2.0, 'frequency_hz': 0.5}], 'pitch': [], 'ramp_s': 1.0},
    'camera': {'render': False},
    'controller': {'type': 'asc', 'preset': 'default'},
}


def short(**changes) -> dict:
    doc = json.loads(json.dumps(SHORT))
    for key, value in changes.items():
        doc[key] = value
    return doc


def test_asc_attenuates_the_excited_axis():
    result = run_in_process(scenario_from_mapping(short()))
    yaw = result.score.axes['yaw']
    assert yaw.excited and not result.score.axes['pitch'].excited
    assert yaw.rms_off_deg == pytest.approx(2.0 / math.sqrt(2.0), rel=0.02)
    assert yaw.attenuation_db > 20.0
    assert yaw.attenuation_measured_db > 20.0
    assert not result.score.diverged
    assert result.score.target_lost_s == 0.0
    doc = result.to_json()
    assert doc['axes']['yaw']['attenuation_db'] == yaw.attenuation_db
    assert doc['mode'] == 'in-process' and doc['controller'] == 'asc' and doc['wall_time_s'] > 0.0
    assert 'yaw' in format_result(result)


def test_motors_off_attenuate_nothing():
    result = run_in_process(scenario_from_mapping(short(controller={'type': 'off'})))
    assert result.score.axes['yaw'].attenuation_db == pytest.approx(0.0, abs=0.3)


def test_same_seed_same_numbers_other_seed_other_noise():
    a = run_in_process(scenario_from_mapping(short()))
    b = run_in_process(scenario_from_mapping(short()))
    c = run_in_process(scenario_from_mapping(short(seed=4)))
    assert a.score.axes['yaw'].rms_on_deg == b.score.axes['yaw'].rms_on_deg
    assert a.score.axes['yaw'].rms_on_deg != c.score.axes['yaw'].rms_on_deg


def test_a_divergent_run_is_a_result_and_stops_early():
    # A loop gain η/φ far above 1/T_s with a one-frame delay: the sampled sliding loop is unstable.
    doc = short(controller={'type': 'asc', 'preset': 'default', 'params': {'eta': 500.0, 'phi': 0.1}})
    result = run_in_process(scenario_from_mapping(doc))
    assert result.score.diverged
    assert result.score.end_s < 32.0
    assert result.score.axes['yaw'].attenuation_db < 0.0


def test_occlusion_counts_lost_time():
    camera = {'render': False, 'occlusions': [[10.0, 11.0]]}
    result = run_in_process(scenario_from_mapping(short(camera=camera)))
    assert result.score.target_lost_s == pytest.approx(1.0, abs=0.11)
    assert result.score.axes['yaw'].attenuation_db > 15.0


def test_in_process_bag_has_the_graph_topics(tmp_path: Path):
    from pantilt_tools.bags import bag_summary

    result = run_in_process(scenario_from_mapping(short()))
    write_run_bag(result, tmp_path / 'bag')
    counts = {t.name: t.count for t in bag_summary(tmp_path / 'bag').topics}
    assert counts['/sim/ground_truth'] == result.record.t.size
    assert counts['/vision/target_angles'] == result.record.frame_t.size
    assert counts['/control/m_hat'] > 0
    with pytest.raises(FileExistsError):
        write_run_bag(result, tmp_path / 'bag')


def _short_case_dir(tmp_path: Path) -> Path:
    """Copies of the paper case files with 12 s runs and no rendering."""
    from pantilt_tools.experiment.cases import SCENARIO_DIR

    tmp_path.mkdir(parents=True, exist_ok=True)
    for case in paper_cases():
        doc = yaml.safe_load((SCENARIO_DIR / case.scenario_file.name).read_text())
        doc['phases'] = {'off_s': 4.0, 'on_s': 16.0, 'window_s': 4.0}
        doc['camera']['render'] = False
        (tmp_path / case.scenario_file.name).write_text(yaml.safe_dump(doc))
    return tmp_path


def test_tables_report_figures_and_json(tmp_path: Path):
    cases = {c.slug: c for c in paper_cases()}
    case_dir = str(_short_case_dir(tmp_path / 'cases'))
    jobs = [
        Job(cases['both-0.6'], 'asc', 'default', scenario_dir=case_dir),
        Job(cases['both-0.6'], 'avc', 'default', scenario_dir=case_dir),
        Job(cases['yaw-0.6'], 'asc', 'default', scenario_dir=case_dir),
    ]
    results, report = run_tables(tmp_path / 'out', jobs=jobs, workers=2, stream=io.StringIO())
    assert [r.error for r in results] == ['', '', '']
    text = report.read_text()
    for n in (1, 2, 3, 4):
        assert f'## Table {n}:' in text
    assert '/ 16.98' in text and '/ 12.32' in text and '/ 24.51' in text  # the paper's cells beside ours
    assert 'failed' not in text and 'not run / 17.88' in text
    for name in ('fig7_two_axis_0.6.png', 'fig8_estimates.png', 'fig5_single_0.6.png'):
        assert (tmp_path / 'out' / name).stat().st_size > 10_000
    doc = json.loads((tmp_path / 'out' / 'runs' / 'both-0.6-asc.json').read_text())
    assert set(doc['axes']) == {'yaw', 'pitch'}
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summary['failed'] == []


def test_a_failed_run_is_reported_not_raised(tmp_path: Path):
    case = paper_cases()[0]
    jobs = [Job(case, 'asc', 'no-such-preset', scenario_dir=str(tmp_path))]
    results, report = run_tables(tmp_path / 'out', jobs=jobs, workers=1, stream=io.StringIO())
    assert results[0].error
    assert 'failed' in report.read_text()
    assert markdown_report(results, 'x', 'in-process', 0.0).count('failed') >= 1


def test_cli_experiment_writes_json_and_plot(tmp_path: Path, capsys):
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump(short()))
    code = cli.main(
        ['experiment', str(path), '--json', str(tmp_path / 'r.json'), '--plot', str(tmp_path / 'r.png')]
    )
    assert code == 0
    out = capsys.readouterr().out
    assert 'short: asc (default), in-process' in out
    assert json.loads((tmp_path / 'r.json').read_text())['axes']['yaw']['attenuation_db'] > 20.0
    assert (tmp_path / 'r.png').stat().st_size > 10_000


def test_cli_refuses_an_invalid_scenario_with_the_key(tmp_path: Path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(short(camera={'rate_hz': -1})))
    assert cli.main(['experiment', str(path)]) == 2
    assert 'camera.rate_hz' in capsys.readouterr().err


def test_cli_refuses_compose_without_graph(tmp_path: Path, capsys):
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump(short()))
    assert cli.main(['experiment', str(path), '--compose']) == 2
    assert '--compose needs --graph' in capsys.readouterr().err


@pytest.mark.parametrize('argv, reason', [
    (['--thread-priority', '50'], '--thread-priority needs --graph'),
    (['--graph', '--thread-priority', '100'], '--thread-priority: 0..99 expected, got 100'),
    (['--graph', '--thread-priority', '-1'], '--thread-priority: 0..99 expected, got -1'),
])
def test_cli_refuses_a_thread_priority_it_cannot_use(tmp_path: Path, capsys, argv, reason):
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump(short()))
    assert cli.main(['experiment', str(path), *argv]) == 2
    assert reason in capsys.readouterr().err


def test_a_fault_the_hardware_reported_is_a_warning_beside_the_score():
    result = run_in_process(scenario_from_mapping(short()))
    assert 'WARNING' not in format_result(result) and 'warnings' not in result.to_json()
    result.diagnostics = {
        'hardware: dynamixel': {'faults': '1', 'active': 'False', 'last_fault':
                                'dynamixel: servo 1 bus watchdog tripped (no packet for 0.5 s)'},
        'controller: control law': {'faults': 'n/a'},
        'tracker': {'faults': '0'},
        'disturbance: stewart platform': {'faults': '2', 'last_fault': 'leg 3 beyond its stroke'},
    }
    text = format_result(result)
    assert ('WARNING hardware: 1 fault(s) during the run, not active at the end (last: dynamixel: servo 1 '
            'bus watchdog tripped (no packet for 0.5 s)): the score includes time with the motors off'
            ) in text
    assert 'WARNING disturbance: 2 fault(s) during the run (last: leg 3 beyond its stroke)\n' in text + '\n'
    assert text.count('WARNING') == 2
    assert result.to_json()['warnings'] == [line.split('WARNING ')[1] for line in text.splitlines()
                                            if 'WARNING' in line]
