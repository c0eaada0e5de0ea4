"""ros2_ws/launch/hil.py's node list, without starting anything: the graph on the emulated rig, --foxglove."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

LAUNCH = Path(__file__).resolve().parents[2] / 'launch' / 'hil.py'


def hil_module():
    spec = importlib.util.spec_from_file_location('hil_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def nodes_for(argv: list[str], tmp_path: Path) -> list:
    hil = hil_module()
    parser = argparse.ArgumentParser()
    hil.add_arguments(parser)
    args = parser.parse_args([*argv, '--link', str(tmp_path / 'ttyDXL')])
    return hil.build_nodes(args)


def test_the_graph_on_the_emulated_rig(tmp_path: Path) -> None:
    nodes = nodes_for(['--controller', 'asc', '--preset', 'yaw-0.5'], tmp_path)
    executables = [n.executable for n in nodes]
    assert executables == ['rig_emulator', 'hardware', 'tracker', 'controller', 'disturbance']
    hardware = nodes[1]
    assert f'dynamixel.port:={tmp_path / "ttyDXL"}' in hardware.ros_arguments
    assert 'autostart:=false' in hardware.ros_arguments


def test_foxglove_adds_the_bridge_on_the_port_asked(tmp_path: Path) -> None:
    assert 'foxglove_bridge' not in [n.executable for n in nodes_for([], tmp_path)]
    for argv, port in ((['--foxglove'], 8765), (['--foxglove', '8800'], 8800)):
        bridges = [n for n in nodes_for(argv, tmp_path) if n.executable == 'foxglove_bridge']
        assert len(bridges) == 1
        assert any(f'port:={port}' in a for a in bridges[0].ros_arguments), bridges[0].ros_arguments
    identify = nodes_for(['--identify', str(tmp_path / 'model.yaml'), '--foxglove'], tmp_path)
    assert [n.executable for n in identify][-2:] == ['identify', 'foxglove_bridge']


def _dither(nodes: list) -> str:
    return next(a for a in nodes[1].ros_arguments if a.startswith('torque_dither:='))


def test_auto_torque_dither_follows_the_controller_the_node_will_run(tmp_path: Path) -> None:
    # the default controller (ros2_ws/config/controller.yaml: asc), or --controller
    assert _dither(nodes_for([], tmp_path)) == 'torque_dither:=true'
    assert _dither(nodes_for(['--controller', 'avc'], tmp_path)) == 'torque_dither:=false'
    # a params file that chooses the AVC, with no --controller: the AVC runs, so no dither
    avc = tmp_path / 'avc.yaml'
    avc.write_text('controller:\n  ros__parameters:\n    controller: avc\n', encoding='utf-8')
    assert _dither(nodes_for(['--controller-params', str(avc)], tmp_path)) == 'torque_dither:=false'
    # --controller wins over the files; --torque-dither on/off over both
    assert _dither(nodes_for(['--controller-params', str(avc), '--controller', 'asc'], tmp_path)) \
        == 'torque_dither:=true'
    assert _dither(nodes_for(['--controller-params', str(avc), '--torque-dither', 'on'], tmp_path)) \
        == 'torque_dither:=true'
    # a file that sets something else leaves the choice before it
    other = tmp_path / 'other.yaml'
    other.write_text('controller:\n  ros__parameters:\n    enabled: true\n', encoding='utf-8')
    assert _dither(nodes_for(['--controller-params', str(avc), '--controller-params', str(other)],
                             tmp_path)) == 'torque_dither:=false'
