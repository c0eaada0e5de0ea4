"""The launch scripts of ros2_ws/launch and the node descriptions they share (pantilt_tools.launch.graph)."""

import subprocess
import sys
from pathlib import Path

import pytest

from pantilt_tools.launch import LaunchError
from pantilt_tools.launch.graph import (
    controller_node,
    disturbance_node,
    hardware_node,
    node_parameters,
    resolve_preset,
    tracker_node,
)

WS = Path(__file__).resolve().parents[2]
SCRIPTS = sorted(p.name for p in (WS / 'launch').glob('*.py'))


@pytest.mark.parametrize('script', SCRIPTS)
def test_script_help(script):
    result = subprocess.run([sys.executable, str(WS / 'launch' / script), '--help'],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stderr
    assert '--domain-id' in result.stdout or script == 'demo.py'


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    (tmp_path / 'config' / 'disturbance').mkdir(parents=True)
    (tmp_path / 'config' / 'disturbance.yaml').write_text('/**:\n  ros__parameters: {}\n')
    (tmp_path / 'config' / 'disturbance' / 'yaw-0.3.yaml').write_text('/**:\n  ros__parameters: {}\n')
    (tmp_path / 'config' / 'shared.yaml').write_text('/**:\n  ros__parameters: {}\n')
    monkeypatch.setenv('PANTILT_WS', str(tmp_path))
    return tmp_path


def test_node_parameters_own_file_then_extras(workspace, capsys):
    extra = workspace / 'config' / 'shared.yaml'
    assert node_parameters('disturbance', [extra]) == [workspace / 'config/disturbance.yaml', extra]
    assert node_parameters('tracker') == []
    assert 'tracker: no params file' in capsys.readouterr().out
    with pytest.raises(LaunchError, match='params file not found'):
        node_parameters('tracker', [workspace / 'nope.yaml'])


@pytest.mark.parametrize(('preset', 'expected'), [
    ('yaw-0.3', 'config/disturbance/yaw-0.3.yaml'),
    ('shared', 'config/shared.yaml'),
    ('config/disturbance.yaml', 'config/disturbance.yaml'),
])
def test_resolve_preset(workspace, monkeypatch, preset, expected):
    monkeypatch.chdir(workspace)
    assert resolve_preset(preset, 'disturbance').resolve() == (workspace / expected).resolve()


def test_resolve_preset_unknown_lists_the_presets(workspace):
    with pytest.raises(LaunchError, match=r"preset 'yaw-9'.*presets in .*disturbance: yaw-0.3"):
        resolve_preset('yaw-9', 'disturbance')


def test_graph_nodes(workspace):
    d = disturbance_node(sim_time=True, quiet=True)
    assert (d.package, d.executable, d.label, d.required) == ('stewart_disturbance', 'disturbance',
                                                              'disturbance', True)
    assert d.ros_arguments == ('-p', 'use_sim_time:=true')
    h = hardware_node(lockstep=True, quiet=True)
    assert (h.package, h.executable, h.label) == ('pantilt_hw', 'hardware', 'hardware')
    assert h.ros_arguments == ('-p', 'backend:=sim', '-p', 'sim_time:=true', '-p', 'lockstep:=true')
    assert 'use_sim_time:=true' not in ' '.join(h.ros_arguments)   # the simulator owns time
    t = tracker_node(quiet=True)
    assert (t.package, t.executable, t.ros_arguments) == ('pantilt_vision', 'tracker', ())
    c = controller_node(controller='avc', sim_time=True, quiet=True)
    assert (c.package, c.executable) == ('pantilt_control', 'controller')
    assert c.ros_arguments == ('-p', 'use_sim_time:=true', '-p', 'controller:=avc')
    assert controller_node(controller='off', quiet=True).ros_arguments == ('-p', 'controller:=off')
    assert controller_node(quiet=True).ros_arguments == ()
    with pytest.raises(LaunchError, match='controller'):
        controller_node(controller='pid', quiet=True)


def test_the_disturbance_node_runs_a_tier_below_the_graph(tmp_path):
    from pantilt_tools.experiment.graph import graph_nodes
    from pantilt_tools.experiment.scenario import load_scenario
    from pantilt_tools.launch.graph import RIG_PRIORITY_BELOW, rig_priority

    assert rig_priority(0) == 0 and rig_priority(5) == 1 and rig_priority(50) == 50 - RIG_PRIORITY_BELOW
    with pytest.raises(LaunchError, match=r'0\.\.99'):
        rig_priority(100)
    scenario = load_scenario(Path(__file__).resolve().parents[2] / 'scenarios' / 'demo.yaml')
    for compose in (False, True):
        nodes = graph_nodes(scenario, tmp_path, str(tmp_path / 'nodes.log'), live=True, compose=compose,
                            thread_priority=50)
        priorities = {n.label: [a for a in n.ros_arguments if a.startswith('thread_priority:=')]
                      for n in nodes}
        assert priorities.pop('disturbance') == [f'thread_priority:={50 - RIG_PRIORITY_BELOW}']
        assert len(priorities) == (2 if compose else 3)
        assert all(p == ['thread_priority:=50'] for p in priorities.values()), priorities
