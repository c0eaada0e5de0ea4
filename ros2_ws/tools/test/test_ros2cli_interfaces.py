"""pantilt_tools.ros2cli.interfaces: type lookup, message -> YAML/CSV, YAML -> message."""

from __future__ import annotations

import pytest
import yaml
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import ParameterDescriptor
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Bool, Float64MultiArray, Int8, String, UInt8MultiArray
from std_srvs.srv import SetBool

from pantilt_tools.ros2cli.interfaces import (
    InterfaceError,
    full_type_name,
    get_field,
    get_message,
    get_service,
    message_to_csv,
    message_to_ordereddict,
    message_to_yaml,
    parse_yaml_values,
    set_message_fields,
    type_name_of,
)


@pytest.mark.parametrize(('name', 'cls'), [
    ('std_msgs/msg/String', String),
    ('std_msgs/String', String),
    ('sensor_msgs/msg/Image', Image),
])
def test_get_message(name, cls) -> None:
    assert get_message(name) is cls
    assert type_name_of(cls()) == full_type_name(name)


@pytest.mark.parametrize('name', ['std_msgs/msg/Strin', 'nope_msgs/msg/X', 'String', 'a/b/c/d', '',
                                  'std_msgs/msg/string-1'])
def test_get_message_rejects(name) -> None:
    with pytest.raises(InterfaceError, match='invalid'):
        get_message(name)


def test_get_service() -> None:
    assert get_service('std_srvs/srv/SetBool') is SetBool
    with pytest.raises(InterfaceError, match='service type'):
        get_service('std_srvs/srv/Nope')


def test_yaml_matches_ros2cli_shape() -> None:
    msg = Vector3Stamped()
    msg.header.stamp.sec = 3
    msg.header.frame_id = 'cam'
    msg.vector.x = 0.5
    assert message_to_yaml(msg) == (
        'header:\n  stamp:\n    sec: 3\n    nanosec: 0\n  frame_id: cam\n'
        'vector:\n  x: 0.5\n  y: 0.0\n  z: 0.0\n')
    js = JointState(name=['pan', 'tilt'], position=[1.0, 2.0])
    assert yaml.safe_load(message_to_yaml(js))['position'] == [1.0, 2.0]
    assert yaml.safe_load(message_to_yaml(js))['name'] == ['pan', 'tilt']


def test_truncation_and_flags() -> None:
    img = Image(height=1, width=200, encoding='mono8', step=200, data=bytes(range(200)))
    plain = message_to_ordereddict(img, truncate_length=3)
    assert plain['data'] == [0, 1, 2, '...']
    assert message_to_ordereddict(img, truncate_length=3)['encoding'] == 'mon...'
    assert message_to_ordereddict(img, no_arr=True)['data'].startswith('<array type')
    assert message_to_ordereddict(img, no_str=True)['encoding'] == '<string length: 5>'
    assert message_to_ordereddict(img)['data'] == list(range(200))


def test_csv() -> None:
    js = JointState(name=['pan', 'tilt'], position=[1.0, 2.0])
    assert message_to_csv(js) == '0,0,,pan,tilt,1.0,2.0'
    assert message_to_csv(Bool(data=True)) == 'True'


def test_get_field() -> None:
    msg = CameraInfo()
    msg.k[0] = 400.0
    assert get_field(msg, 'k')[0] == 400.0
    assert get_field(msg, 'header.stamp.sec') == 0
    with pytest.raises(InterfaceError, match="'nope'"):
        get_field(msg, 'header.nope')


@pytest.mark.parametrize(('cls', 'text', 'check'), [
    (String, 'data: hello', lambda m: m.data == 'hello'),
    (String, '{}', lambda m: m.data == ''),
    (String, '', lambda m: m.data == ''),
    (Int8, 'data: -5', lambda m: m.data == -5),
    (Float64MultiArray, 'data: [1, 2.5]', lambda m: list(m.data) == [1.0, 2.5]),
    (UInt8MultiArray, 'data: [1, 255]', lambda m: list(m.data) == [1, 255]),
    (JointState, '{name: [pan], position: [0.1], header: {frame_id: x, stamp: {sec: 2}}}',
     lambda m: m.name == ['pan'] and m.header.stamp.sec == 2 and m.header.frame_id == 'x'),
    (CameraInfo, 'k: [1, 0, 0, 0, 1, 0, 0, 0, 1]', lambda m: m.k[4] == 1.0),
    (ParameterDescriptor, 'floating_point_range: [{from_value: 0.0, to_value: 1.0}]',
     lambda m: m.floating_point_range[0].to_value == 1.0),
    (Bool, 'data: true', lambda m: m.data is True),
])
def test_set_message_fields(cls, text, check) -> None:
    msg = cls()
    set_message_fields(msg, parse_yaml_values(text))
    assert check(msg)


@pytest.mark.parametrize(('cls', 'text', 'match'), [
    (String, 'dat: x', "no field 'dat'"),
    (Int8, 'data: 300', 'out of range'),
    (Int8, 'data: 1.5', 'expected an integer'),
    (Bool, 'data: 1', 'true/false'),
    (Float64MultiArray, 'data: 3', 'expected a list'),
    (Float64MultiArray, 'data: [a]', r'data\[0\]'),
    (CameraInfo, 'k: [1, 2]', 'k'),
    (JointState, 'header: 5', 'header'),
    (String, '[1, 2]', 'dictionary'),
    (String, '{data: [', 'not valid YAML'),
])
def test_set_message_fields_rejects(cls, text, match) -> None:
    with pytest.raises(InterfaceError, match=match):
        set_message_fields(cls(), parse_yaml_values(text))
