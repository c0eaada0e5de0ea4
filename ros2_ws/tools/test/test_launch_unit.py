"""Unit tests of the launch library's pure parts: Node, overrides, resolution, environment, CLI."""

import argparse
import os
import socket
import stat
from pathlib import Path

import pytest
import yaml

from pantilt_tools.launch import (
    Launch,
    LaunchError,
    Node,
    domain_is_free,
    free_domain_id,
    launch_environment,
    launch_main,
    parameter_override,
    resolve_executable,
)
from pantilt_tools.launch.cli import apply_overrides
from pantilt_tools.launch.environment import _domain_ports
from pantilt_tools.launch.launcher import exit_status
from pantilt_tools.launch.node import parameters_yaml


@pytest.fixture
def prefix(tmp_path, monkeypatch):
    """A fake ament prefix with package fakepkg: one executable, one plain file."""
    (tmp_path / 'share/ament_index/resource_index/packages').mkdir(parents=True)
    (tmp_path / 'share/ament_index/resource_index/packages/fakepkg').touch()
    lib = tmp_path / 'lib/fakepkg'
    lib.mkdir(parents=True)
    exe = lib / 'talker'
    exe.write_text('#!/bin/sh\nexit 0\n')
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    (lib / 'notexec').write_text('data')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    return tmp_path


@pytest.mark.parametrize(('kwargs', 'field'), [
    ({'name': 'bad-name'}, 'name'),
    ({'name': '9lives'}, 'name'),
    ({'namespace': 'a//b'}, 'namespace'),
    ({'namespace': '/a/'}, 'namespace'),
    ({'output': 'screen'}, 'output'),
    ({'output': 'file:'}, 'output'),
    ({'respawn_delay_s': -0.1}, 'respawn_delay_s'),
    ({'respawn_delay_s': float('nan')}, 'respawn_delay_s'),
    ({'required': True, 'respawn': True}, 'required and respawn'),
    ({'parameters': [42]}, 'parameters'),
])
def test_node_rejects_invalid_fields(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Node('pkg', 'exe', **kwargs)


@pytest.mark.parametrize(('package', 'executable'), [('', 'exe'), ('pkg', ''), ('pkg', 'bin/exe')])
def test_node_rejects_bad_package_or_executable(package, executable):
    with pytest.raises(ValueError):
        Node(package, executable)


def test_node_options_are_keyword_only():
    with pytest.raises(TypeError):
        Node('pkg', 'exe', 'name')  # type: ignore[misc]


def test_node_command_orders_ros_arguments():
    node = Node('pkg', 'exe', name='n1', namespace='stewart', arguments=['--flag'],
                remappings=[('/a', '/b')], ros_arguments=['-p', 'k:=1'])
    cmd = node.command('/x/lib/pkg/exe', ['/f1.yaml', Path('/f2.yaml')])
    assert cmd == ['/x/lib/pkg/exe', '--flag', '--ros-args', '-r', '__node:=n1', '-r', '__ns:=/stewart',
                   '--params-file', '/f1.yaml', '--params-file', '/f2.yaml', '-r', '/a:=/b', '-p', 'k:=1']


def test_node_command_minimal_and_label():
    node = Node('pkg', 'exe')
    assert node.label == 'exe'
    assert node.command('/e', []) == ['/e', '--ros-args']
    assert Node('pkg', 'exe', name='other').label == 'other'


def test_node_freezes_sequences():
    params = [{'a': 1}]
    node = Node('pkg', 'exe', parameters=params, remappings=[['x', 'y']], env={'A': 1})
    params.append('more.yaml')
    assert node.parameters == ({'a': 1},)
    assert node.remappings == (('x', 'y'),)
    assert node.env == {'A': '1'}


def test_parameters_yaml_is_a_ros_params_file():
    text = parameters_yaml({'rate_hz': 200.0, 'axes': ('yaw', 'pitch'), 'nested': {'k': 1}})
    assert yaml.safe_load(text) == {
        '/**': {'ros__parameters': {'rate_hz': 200.0, 'axes': ['yaw', 'pitch'], 'nested': {'k': 1}}}}


@pytest.mark.parametrize(('text', 'expected'), [
    ('disturbance:rate_hz:=200.0', ('disturbance', 'rate_hz', '200.0')),
    ('*:use_sim_time:=true', ('*', 'use_sim_time', 'true')),
    ('n:a.b:=[1, 2]', ('n', 'a.b', '[1, 2]')),
    ('n:url:=http://x:1', ('n', 'url', 'http://x:1')),
])
def test_parameter_override_parses(text, expected):
    assert parameter_override(text) == expected


@pytest.mark.parametrize('text', ['rate_hz:=1', 'n:rate_hz=1', 'n:rate_hz:=', ':x:=1', 'n::=1'])
def test_parameter_override_rejects(text):
    with pytest.raises(argparse.ArgumentTypeError):
        parameter_override(text)


def test_apply_overrides_targets_named_node_and_star():
    nodes = [Node('p', 'a', ros_arguments=['-p', 'x:=0']), Node('p', 'b')]
    out = apply_overrides(nodes, [('a', 'x', '1'), ('*', 'use_sim_time', 'true')])
    assert out[0].ros_arguments == ('-p', 'x:=0', '-p', 'x:=1', '-p', 'use_sim_time:=true')
    assert out[1].ros_arguments == ('-p', 'use_sim_time:=true')
    assert apply_overrides(nodes, []) == nodes


def test_apply_overrides_unknown_node():
    with pytest.raises(LaunchError, match=r"no node 'c'.*nodes: a, b"):
        apply_overrides([Node('p', 'a'), Node('p', 'b')], [('c', 'x', '1')])


def test_resolve_executable_found(prefix):
    assert resolve_executable('fakepkg', 'talker') == prefix / 'lib/fakepkg/talker'


@pytest.mark.parametrize(('package', 'executable', 'message'), [
    ('nopkg', 'talker', "Package 'nopkg' not found"),
    ('not a name', 'talker', "Package 'not a name' not found"),
    ('fakepkg', 'listener', "No executable found: 'listener'.*has: talker"),
    ('fakepkg', 'notexec', "No executable found: 'notexec'"),
])
def test_resolve_executable_missing(prefix, package, executable, message):
    with pytest.raises(LaunchError, match=message):
        resolve_executable(package, executable)


def test_launch_environment_defaults():
    base = {'PATH': '/bin', 'ROS_DOMAIN_ID': '7'}
    env = launch_environment(base)
    assert env['ROS_DOMAIN_ID'] == '7'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'].endswith('config/fastdds_profile.xml')
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).is_file()
    assert env['PATH'] == '/bin'
    assert env['OPENBLAS_NUM_THREADS'] == '1'
    assert base == {'PATH': '/bin', 'ROS_DOMAIN_ID': '7'}


def test_launch_environment_overrides_and_keeps_profile():
    env = launch_environment({'FASTRTPS_DEFAULT_PROFILES_FILE': '/mine.xml',
                              'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'OPENBLAS_NUM_THREADS': '2'},
                             domain_id=42, discovery_range=None)
    assert env['OPENBLAS_NUM_THREADS'] == '2'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/mine.xml'


@pytest.mark.parametrize(('kwargs', 'message'), [
    ({'domain_id': -1}, 'domain_id'), ({'domain_id': 233}, 'domain_id'),
    ({'discovery_range': 'localhost'}, 'discovery_range'),
])
def test_launch_environment_rejects(kwargs, message):
    with pytest.raises(LaunchError, match=message):
        launch_environment({}, **kwargs)


def test_domain_ports_follow_rtps_well_known_ports():
    ports = _domain_ports(26)
    assert ports[:4] == [13910, 13911, 13912, 13913]


def test_domain_is_free_sees_a_bound_port_and_a_port_file(tmp_path):
    domain = free_domain_id()
    assert domain_is_free(domain, shm_dir=tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(('0.0.0.0', _domain_ports(domain)[2]))
        assert not domain_is_free(domain, shm_dir=tmp_path)
    (tmp_path / f'fastrtps_port{_domain_ports(domain)[1]}').touch()
    assert not domain_is_free(domain, shm_dir=tmp_path)


def test_free_domain_id_exclusion():
    with pytest.raises(LaunchError, match='no free ROS domain id'):
        free_domain_id(exclude=frozenset(range(0, 233)))


def test_launch_rejects_bad_node_sets():
    with pytest.raises(LaunchError, match='duplicate node names: x'):
        Launch([Node('p', 'x'), Node('q', 'y', name='x')])
    with pytest.raises(LaunchError, match='one, not both'):
        Launch([], domain_id=3, isolated_domain=True)
    with pytest.raises(LaunchError, match='timeout'):
        Launch([], sigint_timeout_s=-1.0)


def test_launch_isolated_domain_is_free_and_in_env():
    launch = Launch([], isolated_domain=True)
    assert launch.domain_id is not None
    assert launch.env['ROS_DOMAIN_ID'] == str(launch.domain_id)
    assert 1 <= launch.domain_id <= 101


def test_launch_wait_before_start():
    with pytest.raises(LaunchError, match='not started'):
        Launch([]).wait(0)


def test_launch_main_help(capsys):
    with pytest.raises(SystemExit) as exc:
        launch_main(lambda args: [], argv=['--help'], description='my launch')
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in ('--domain-id', '--isolated', '-p NODE:NAME:=VALUE', '--discovery-range', 'my launch'):
        assert option in out


@pytest.mark.parametrize('argv', [['-p', 'bad'], ['--domain-id', '300'], ['--isolated', '--domain-id', '3'],
                                  ['--sigint-timeout', '-1']])
def test_launch_main_usage_errors(argv):
    with pytest.raises(SystemExit) as exc:
        launch_main(lambda args: [], argv=argv)
    assert exc.value.code == 2


def test_launch_main_reports_missing_package(prefix, capsys):
    code = launch_main(lambda args: [Node('nopkg', 'x')], argv=['--domain-id', '5'])
    assert code == 1
    assert "Package 'nopkg' not found" in capsys.readouterr().err


def test_launch_main_unknown_override_node(prefix, capsys):
    code = launch_main(lambda args: [Node('fakepkg', 'talker')], argv=['-p', 'other:x:=1'])
    assert code == 1
    assert "no node 'other'" in capsys.readouterr().err


def test_launch_main_script_arguments_reach_build_nodes(prefix, capsys):
    seen = {}

    def build(args):
        seen['rate'] = args.rate
        return [Node('fakepkg', 'talker')]

    code = launch_main(build, lambda p: p.add_argument('--rate', type=float, default=1.0),
                       argv=['--rate', '5', '--domain-id', '9'])
    assert code == 0
    assert seen == {'rate': 5.0}
    out = capsys.readouterr().out
    assert 'ROS_DOMAIN_ID=9' in out
    assert 'talker: exited with code 0' in out


@pytest.mark.parametrize(('returncode', 'status'), [(0, 0), (3, 3), (-9, 137), (-15, 143)])
def test_exit_status(returncode, status):
    assert exit_status(returncode) == status


def test_module_is_ros_free():
    import pantilt_tools.launch as lib
    src = Path(lib.__file__).parent
    for f in src.glob('*.py'):
        assert 'import rclpy' not in f.read_text(), f
    assert os.access(src / '__init__.py', os.R_OK)
