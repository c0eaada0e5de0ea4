"""The node defaults and the paper's named presets in ros2_ws/config: complete, correct, inside the limits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.context import Context

from stewart_disturbance.disturbance_node import DisturbanceNode, _parameter_table, motion_config
from stewart_disturbance.kinematics import StewartPlatform, check_motion
from stewart_disturbance.waveforms import AXES, BaseMotion

CONFIG = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'config'
CASES = {'0.3': [0.3], '0.5': [0.5], '0.6': [0.6], '0.3+0.5': [0.3, 0.5], '0.4+0.6': [0.4, 0.6]}
PRESETS = ({f'{ax}-{c}': ([ax], f) for ax in ('yaw', 'pitch') for c, f in CASES.items()}
           | {f'both-{c}': (['yaw', 'pitch'], CASES[c]) for c in ('0.3', '0.5', '0.6')})


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for k, v in tree.items():
        name = f'{prefix}{k}'
        if isinstance(v, dict):
            out |= flatten(v, name + '.')
        else:
            out[name] = v
    return out


def parameters(*files: Path) -> dict:
    """Declared defaults, then each params file in order (an empty list does not clear, as in rcl)."""
    p = {name: ([] if not isinstance(d, bool | int | float | str | list) else d)
         for name, d, _ in _parameter_table()}
    p['thread_priority'] = 0                  # declared by pantilt_runtime.realtime beside the table
    for f in files:
        doc = yaml.safe_load(f.read_text())
        for name, v in flatten(doc['/**']['ros__parameters']).items():
            assert name in p, f'{f.name}: {name} is not a parameter of the node'
            if v != []:
                assert type(v) is type(p[name]) or p[name] == [], f'{f.name}: {name} has the wrong type'
                p[name] = v
    return p


def expected(axes: list[str], freqs: list[float]) -> BaseMotion:
    tones = [{'amplitude_deg': 2.0, 'frequency_hz': f, 'phase_deg': 0.0} for f in freqs]
    return BaseMotion.from_config({**{a: tones for a in axes}, 'ramp_in_s': 2.0, 'ramp_out_s': 2.0})


def test_the_preset_directory_holds_exactly_the_papers_cases():
    assert sorted(p.stem for p in (CONFIG / 'disturbance').glob('*.yaml')) == sorted(PRESETS)


@pytest.mark.parametrize('name', sorted(PRESETS))
@pytest.mark.parametrize('after_defaults', [False, True])
def test_each_preset_gives_its_case_alone_or_over_the_defaults(name, after_defaults):
    files = [CONFIG / 'disturbance.yaml'] * after_defaults + [CONFIG / 'disturbance' / f'{name}.yaml']
    motion = BaseMotion.from_config(motion_config(parameters(*files)))
    axes, freqs = PRESETS[name]
    t = np.linspace(0.0, 30.0, 601)
    np.testing.assert_allclose(motion.sample(t).value, expected(axes, freqs).sample(t).value, atol=1e-15)
    still = [AXES.index(a) for a in AXES if a not in axes]
    assert not np.any(motion.sample(t).value[still])
    check = check_motion(motion, StewartPlatform(), horizon=60.0)
    assert check.peak_leg_use < 0.5


def test_the_defaults_are_the_two_axis_0_6_hz_case():
    p = parameters(CONFIG / 'disturbance.yaml')
    assert p['rate_hz'] == 100.0 and p['lookahead_s'] == 0.25 and p['lookahead_step_s'] == 0.01
    t = np.linspace(0.0, 20.0, 401)
    np.testing.assert_allclose(BaseMotion.from_config(motion_config(p)).sample(t).value,
                               expected(['yaw', 'pitch'], [0.6]).sample(t).value, atol=1e-15)


def test_the_node_reads_the_files_like_the_launch_scripts_pass_them():
    context = Context()
    rclpy.init(context=context)
    node = None
    try:
        node = DisturbanceNode(context=context, cli_args=[
            '--ros-args', '--params-file', str(CONFIG / 'disturbance.yaml'),
            '--params-file', str(CONFIG / 'disturbance' / 'yaw-0.3.yaml')])
        t = np.linspace(0.0, 10.0, 201)
        np.testing.assert_allclose(node._motion.sample(t).value, expected(['yaw'], [0.3]).sample(t).value,
                                   atol=1e-15)
        assert node.get_parameter('stewart.leg_max_m').value == 0.44
        assert math.isclose(node._check.peak_leg_use, check_motion(expected(['yaw'], [0.3]),
                                                                   StewartPlatform(), 120.0).peak_leg_use)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_chirp_sea_and_replay_parameters_translate_to_their_waveforms(tmp_path):
    base = parameters()
    chirp = BaseMotion.from_config(motion_config({**base, 'waveform': 'chirp', 'chirp.axes': ['pitch', 'z'],
                                                  'chirp.method': 'log', 'ramp_in_s': 0.0}))
    want = BaseMotion.from_config({
        'pitch': [{'kind': 'chirp', 'amplitude_deg': 2.0, 'f0_hz': 0.1, 'f1_hz': 1.0, 'duration_s': 60.0,
                   'method': 'log'}],
        'z': [{'kind': 'chirp', 'amplitude_m': 0.01, 'f0_hz': 0.1, 'f1_hz': 1.0, 'duration_s': 60.0,
               'method': 'log'}], 'ramp_in_s': 0.0, 'ramp_out_s': 2.0})
    t = np.linspace(0.0, 70.0, 351)
    np.testing.assert_allclose(chirp.sample(t).value, want.sample(t).value, atol=1e-15)

    sea = BaseMotion.from_config(motion_config({**base, 'waveform': 'sea', 'sea.seed': 4,
                                                'sea.f_max_hz': 0.8}))
    want = BaseMotion.from_config({a: [{'kind': 'sea', 'rms_deg': 1.0, 'peak_frequency_hz': 0.3, 'gamma': 1.0,
                                        'n_tones': 64, 'seed': 4, 'f_max_hz': 0.8}] for a in ('pitch', 'yaw')}
                                  | {'ramp_in_s': 2.0, 'ramp_out_s': 2.0})
    np.testing.assert_allclose(sea.sample(t).value, want.sample(t).value, atol=1e-15)

    csv = tmp_path / 'rec.csv'
    csv.write_text('t,yaw,pitch\n' + ''.join(f'{k * 0.1:.1f},{np.sin(k / 5):.6f},{np.cos(k / 5):.6f}\n'
                                               for k in range(50)))
    replay = BaseMotion.from_config(motion_config({**base, 'waveform': 'replay', 'replay.file': str(csv),
                                                   'ramp_in_s': 0.0}))
    s = replay.sample(np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(s.value[AXES.index('yaw')], np.radians(np.sin([0.0, 2.0, 4.0])), atol=1e-8)
    np.testing.assert_allclose(s.value[AXES.index('pitch')], np.radians(np.cos([0.0, 2.0, 4.0])), atol=1e-8)
