"""Scenario schema: the issue's example loads; unknown keys and invalid values are refused with the path."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from pantilt_tools.experiment.cases import SCENARIO_DIR, paper_cases
from pantilt_tools.experiment.scenario import Phases, load_scenario, scenario_from_mapping
from pantilt_tools.experiment.schema import ScenarioError, build_dataclass, coerce

EXAMPLE = yaml.safe_load(
    """
name: yaw-0.3
seed: 1
phases: {off_s: 30, on_s: 90, window_s: 30}
disturbance:
  yaw:   [{amplitude_deg: 2.0, frequency_hz: 0.3, phase_deg: 0}]
  pitch: []
rig: {m: [2132.0, 79100.0], friction: 0.5, actuator_lag_s: 0.01, dac_bits: 12,
      accel_full_scale: 20.0, coupling_base: 0.15, coupling_actuator: 0.10}
camera: {rate_hz: 10, delay_frames: 1, focal_px: 800, occlusions: []}
controller: {type: avc, preset: default, params: {}}
"""
)


def with_change(path: str, value: object) -> dict:
    """EXAMPLE with one key (dotted path) set; value DELETE removes it."""
    doc = copy.deepcopy(EXAMPLE)
    *parents, last = path.split('.')
    node = doc
    for key in parents:
        node = node.setdefault(key, {})
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return doc


DELETE = object()


def test_issue_example_loads_with_its_values():
    s = scenario_from_mapping(EXAMPLE)
    assert s.name == 'yaw-0.3' and s.seed == 1
    assert s.phases == Phases(30.0, 90.0, 30.0)
    assert s.rig.m == (2132.0, 79100.0) and s.rig.dac_bits == 12
    assert s.camera.rate_hz == 10.0 and s.camera.delay_frames == 1
    assert s.camera.parameters.focal_px == 800.0
    assert s.controller.type == 'avc' and s.controller.preset == 'default'
    assert s.disturbance.moves('yaw') and not s.disturbance.moves('pitch')
    motion = s.disturbance.base_motion()
    # 2° at 0.3 Hz, phase 0, no ramp: a quarter period in, the yaw is at its peak.
    sample = motion.sample(1.0 / (4 * 0.3))
    assert math.degrees(sample.value[5]) == pytest.approx(2.0, rel=1e-9)


def test_defaults_fill_what_is_left_out():
    s = scenario_from_mapping({'name': 'quiet', 'controller': {'type': 'off'}})
    assert s.phases.total_s == 120.0
    assert s.joint_state_rate_hz == 100.0
    assert s.camera.image_sign == (1.0, -1.0)
    assert not s.disturbance.moves('yaw')


@pytest.mark.parametrize(
    ('path', 'value', 'where', 'reason'),
    [
        ('colour', 'red', 'colour', 'unknown key'),
        ('phases.off_z', 3, 'phases.off_z', 'unknown key'),
        ('phases.window_s', 31, 'phases.window_s', 'must not exceed'),
        ('phases.on_s', -1, 'phases.on_s', '> 0'),
        ('phases.off_s', 'long', 'phases.off_s', 'a number expected'),
        ('seed', -3, 'seed', '≥ 0'),
        ('seed', 1.5, 'seed', 'an integer expected'),
        ('name', DELETE, 'name', 'required'),
        ('rig.mass', 3, 'rig.mass', 'unknown key'),
        ('rig.m', [1.0], 'rig.m', 'a list of 2 values'),
        ('rig.m', [1.0, -2.0], 'rig.m', 'positive'),
        ('rig.dac_bits', True, 'rig.dac_bits', 'an integer expected'),
        ('rig.friction', -0.1, 'rig.friction', 'invalid value'),
        ('rig.joint_state_rate_hz', 0, 'rig.joint_state_rate_hz', '> 0 Hz'),
        ('rig.backend', 'dynamixel', 'rig.backend', 'one of sim, dynamixel-emulated'),
        ('rig.backend', 3, 'rig.backend', 'a string expected'),
        ('rig.torque_dither', 'yes', 'rig.torque_dither', 'expected'),
        ('rig.torque_dither_hold_s', 0.5, 'rig.torque_dither_hold_s', 'a duration in [0, 0.1] s expected'),
        ('camera.rate_hz', 0, 'camera.rate_hz', '> 0 Hz'),
        ('camera.delay_frames', -1, 'camera.delay_frames', '≥ 0'),
        ('camera.focal_px', -800, 'camera.focal_px', 'positive'),
        ('camera.fps', 10, 'camera.fps', 'unknown key'),
        ('camera.render', 'yes', 'camera.render', 'true or false'),
        ('camera.occlusions', [[5, 2]], 'camera.occlusions', 'start < end'),
        ('camera.image_sign', [1, 2], 'camera.image_sign', '1 or -1'),
        ('controller.type', 'pid', 'controller.type', 'one of asc, avc, off'),
        ('controller.preset', 'fast', 'controller.preset', 'paper'),
        ('controller.gain', 3, 'controller.gain', 'unknown key'),
        ('controller.params', {'taps': 0}, 'controller.params.taps', '1..4096'),
        ('controller.params', {'nonsense': 1}, 'controller.params.nonsense', 'unknown key'),
        ('controller.params', {'inner': {'kp': -1}}, 'controller.params.inner.kp', 'positive'),
        (
            'controller.params',
            {'model_file': '/no/such.yaml'},
            'controller.params.model_file',
            'does not exist',
        ),
        ('tracker', {'threshold_level': 300}, 'tracker.threshold_level', ''),
        ('tracker', {'levels': 3}, 'tracker.levels', 'unknown key'),
        ('disturbance.yaw', [{'amplitude_deg': 2.0}], 'disturbance.yaw[0]', 'frequency_hz'),
        ('disturbance.heave', [], 'disturbance', "unknown key 'heave'"),
        (
            'disturbance.yaw',
            [{'amplitude_deg': 2.0, 'frequency_hz': 0.3, 'colour': 1}],
            'disturbance.yaw[0]',
            'colour',
        ),
        ('disturbance', [1, 2], 'disturbance', 'a mapping expected'),
    ],
)
def test_invalid_values_are_refused_with_key_path_and_reason(path, value, where, reason):
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(with_change(path, value))
    assert info.value.path == where, str(info.value)
    assert reason in info.value.reason


@pytest.mark.parametrize('backend', ['sim', 'dynamixel-emulated'])
def test_rig_backend_is_kept_and_round_trips(backend):
    scenario = scenario_from_mapping(with_change('rig.backend', backend))
    assert scenario.rig_backend == backend
    assert scenario_from_mapping(scenario.to_mapping()).rig_backend == backend


def test_torque_dither_and_its_hold_are_kept_and_round_trip():
    doc = with_change('rig.torque_dither', True)
    doc['rig']['torque_dither_hold_s'] = 0.01
    scenario = scenario_from_mapping(doc)
    assert scenario.torque_dither and scenario.torque_dither_hold_s == 0.01
    again = scenario_from_mapping(scenario.to_mapping())
    assert again.torque_dither and again.torque_dither_hold_s == 0.01
    assert not scenario_from_mapping(with_change('rig.backend', 'sim')).torque_dither


def test_off_controller_takes_no_parameters():
    doc = with_change('controller', {'type': 'off', 'params': {'taps': 3}})
    with pytest.raises(ScenarioError, match=r'controller\.params: the off controller takes no parameters'):
        scenario_from_mapping(doc)


def test_other_waveforms_go_through_the_disturbance_package():
    doc = with_change('disturbance', {'yaw': [{'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.4}]})
    s = scenario_from_mapping(doc)
    assert s.disturbance.moves('yaw')
    values = s.disturbance.base_motion().sample(10.0).value
    assert math.isfinite(values[5]) and values[5] != 0.0


def test_zero_amplitude_axis_does_not_count_as_moved():
    doc = with_change('disturbance', {'pitch': [{'amplitude_deg': 0.0, 'frequency_hz': 0.5}]})
    assert not scenario_from_mapping(doc).disturbance.moves('pitch')


def test_file_errors_name_the_file(tmp_path: Path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ScenarioError, match=r'missing\.yaml: cannot read'):
        load_scenario(missing)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(ScenarioError, match=r'bad\.yaml: not valid YAML'):
        load_scenario(bad)
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump(with_change('camera.rate_hz', -5)))
    with pytest.raises(ScenarioError, match=r'wrong.yaml: camera.rate_hz: .*> 0 Hz'):
        load_scenario(wrong)


def test_round_trip_through_to_mapping():
    s = scenario_from_mapping(EXAMPLE)
    again = scenario_from_mapping(s.to_mapping())
    assert again.rig == s.rig and again.phases == s.phases and again.camera == s.camera
    assert again.disturbance.config() == s.disturbance.config()


def test_every_shipped_scenario_loads():
    files = sorted(SCENARIO_DIR.glob('*.yaml'))
    assert len(files) >= 14
    for path in files:
        load_scenario(path)


def test_paper_case_files_exist_and_move_the_right_axes():
    for case in paper_cases():
        s = load_scenario(case.scenario_file)
        moved = tuple(axis for axis in ('yaw', 'pitch') if s.disturbance.moves(axis))
        assert moved == case.scored_axes, case


@pytest.mark.parametrize(
    ('value', 'hint', 'expected'),
    [
        (3, float, 3.0),
        (2.0, int, 2),
        ([1, 2], tuple[float, float], (1.0, 2.0)),
        ([[0, 1], [2, 3]], tuple[tuple[float, float], ...], ((0.0, 1.0), (2.0, 3.0))),
        (None, float | None, None),
        (True, bool, True),
    ],
)
def test_coerce_accepts(value, hint, expected):
    assert coerce(value, hint, 'k') == expected


@pytest.mark.parametrize(
    ('value', 'hint'),
    [('3', float), (True, float), (2.5, int), ('x', int), (1, bool), ([1], tuple[float, float]), (3, str)],
)
def test_coerce_refuses(value, hint):
    with pytest.raises(ScenarioError) as info:
        coerce(value, hint, 'a.b')
    assert info.value.path == 'a.b'


def test_build_dataclass_keeps_preset_values():
    base = Phases(10.0, 20.0, 5.0)
    assert build_dataclass(Phases, {'on_s': 40}, 'phases', base=base) == Phases(10.0, 40.0, 5.0)


@pytest.mark.parametrize(
    ('controller', 'group', 'stated'),
    [
        ('asc', 'single-tone', 25.14),
        ('asc', 'dual-tone', 20.77),
        ('avc', 'single-tone', 23.0),  # the paper rounds 22.99 to 23
        ('avc', 'dual-tone', 12.73),
        ('avc', 'two-axis', 15.18),
    ],
)
def test_the_papers_stated_averages_are_the_means_of_its_tables(controller, group, stated):
    from pantilt_tools.experiment.cases import paper_average

    assert paper_average(controller, group) == pytest.approx(stated, abs=0.015)


def test_the_papers_asc_two_axis_average_is_not_its_table_mean():
    from pantilt_tools.experiment.cases import PAPER_STATED_AVERAGES, paper_average

    assert paper_average('asc', 'two-axis') == pytest.approx(17.92, abs=0.005)
    assert PAPER_STATED_AVERAGES['asc']['two-axis'] == 17.57


@pytest.mark.parametrize(
    ('file', 'slug'),
    [('demo.yaml', 'both-0.6'), ('paper-pitch-0.3+0.5.yaml', 'pitch-0.3+0.5'), ('off-harmonic.yaml', None)],
)
def test_paper_case_for_a_scenario(file, slug):
    from pantilt_tools.experiment.cases import paper_case_for

    case = paper_case_for(load_scenario(SCENARIO_DIR / file))
    assert (case.slug if case else None) == slug
