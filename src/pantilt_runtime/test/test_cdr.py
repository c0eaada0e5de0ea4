"""The hand-written CDR bytes deserialise with rclpy to the intended messages; read_image reads rclpy's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, Float64MultiArray, Header

from pantilt_runtime import cdr

# frame ids of every length mod 8, so each alignment case after a string comes up
FRAME_IDS = ['', 'a', 'ab', 'abc', 'abcd', 'abcde', 'camera_optical_frame', 'ä', 'x' * 7, 'x' * 8]


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_header(frame_id: str) -> None:
    msg = deserialize_message(cdr.header(12, 345, frame_id), Header)
    assert (msg.stamp.sec, msg.stamp.nanosec, msg.frame_id) == (12, 345, frame_id)


def test_negative_seconds_and_bool_and_clock() -> None:
    assert deserialize_message(cdr.header(-3, 7), Header).stamp.sec == -3
    assert deserialize_message(cdr.bool_msg(True), Bool).data is True
    assert deserialize_message(cdr.bool_msg(False), Bool).data is False
    c = deserialize_message(cdr.clock(5, 999_999_999), Clock)
    assert (c.clock.sec, c.clock.nanosec) == (5, 999_999_999)


@pytest.mark.parametrize('values', [[], [1.5], [1.0, -2.0], [math.nan, math.inf, 3.0]])
def test_float64_multi_array(values: list[float]) -> None:
    msg = deserialize_message(cdr.float64_multi_array(values), Float64MultiArray)
    assert list(msg.layout.dim) == [] and msg.layout.data_offset == 0
    np.testing.assert_array_equal(np.asarray(msg.data), np.asarray(values, dtype=float))


@pytest.mark.parametrize('labels', [[], ['x'], ['joint', 'abcde']])
@pytest.mark.parametrize('values', [[], [1.5], [1.0, -2.0, math.inf]])
def test_read_float64_multi_array_of_rclpys_bytes(labels: list[str], values: list[float]) -> None:
    from std_msgs.msg import MultiArrayDimension

    msg = Float64MultiArray(data=values)
    msg.layout.dim = [MultiArrayDimension(label=label, size=3, stride=4) for label in labels]
    msg.layout.data_offset = 2
    data = serialize_message(msg)
    assert cdr.read_float64_multi_array(data) == tuple(values)
    assert cdr.read_float64_multi_array(cdr.float64_multi_array(values)) == tuple(values)
    if values:
        with pytest.raises(cdr.CdrError, match='truncated at data'):
            cdr.read_float64_multi_array(data[:-1])


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_vector3_stamped(frame_id: str) -> None:
    data = cdr.vector3_stamped(1, 2, frame_id, 0.1, -0.2, math.nan)
    msg = deserialize_message(data, Vector3Stamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (1, 2, frame_id)
    assert msg.vector.x == 0.1 and msg.vector.y == -0.2 and math.isnan(msg.vector.z)
    assert cdr.read_stamp(data) == (1, 2)


@pytest.mark.parametrize('frame_id', FRAME_IDS[:5])
@pytest.mark.parametrize('names', [[], ['pan'], ['pan', 'tilt'], ['pan_camera', 'tilt_camera', 'pan_joint']])
def test_joint_state(frame_id: str, names: list[str]) -> None:
    n = len(names)
    pos, vel, eff = [0.5 * i for i in range(n)], [-1.0 * i for i in range(n)], []
    msg = deserialize_message(cdr.joint_state(7, 8, frame_id, names, pos, vel, eff), JointState)
    assert msg.header.frame_id == frame_id and list(msg.name) == names
    assert list(msg.position) == pos and list(msg.velocity) == vel and list(msg.effort) == eff


@pytest.mark.parametrize('frame_id', FRAME_IDS[:4])
@pytest.mark.parametrize('encoding', ['mono8', 'bgr8', 'mono16', ''])
def test_image_round_trip(frame_id: str, encoding: str) -> None:
    pixels = np.arange(6 * 5, dtype=np.uint8).tobytes()
    data = cdr.image(3, 4, frame_id, 5, 6, encoding, False, 6, pixels)
    msg = deserialize_message(data, Image)
    fields = (msg.height, msg.width, msg.encoding, msg.step, msg.header.frame_id)
    assert fields == (5, 6, encoding, 6, frame_id)
    assert bytes(msg.data) == pixels
    view = cdr.read_image(serialize_message(msg))          # and the reader reads rclpy's bytes
    assert (view.sec, view.nanosec, view.frame_id, view.height, view.width) == (3, 4, frame_id, 5, 6)
    assert (view.encoding, view.is_bigendian, view.step, bytes(view.data)) == (encoding, False, 6, pixels)


def test_read_image_refuses_malformed_bytes() -> None:
    good = cdr.image(0, 0, 'f', 2, 2, 'mono8', False, 2, b'\x01\x02\x03\x04')
    with pytest.raises(cdr.CdrError, match='truncated at data'):
        cdr.read_image(good[:-1])
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        cdr.read_image(b'\x00\x00' + good[2:])
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.read_image(good[:10])
    with pytest.raises(cdr.CdrError, match='12 needed'):
        cdr.read_stamp(b'\x00\x01\x00\x00')


@pytest.mark.parametrize('frame_id', FRAME_IDS[:4])
@pytest.mark.parametrize('names', [[], ['base'], ['a', 'bcd']])
def test_read_multi_dof_joint_trajectory(frame_id: str, names: list[str]) -> None:
    from geometry_msgs.msg import Quaternion, Transform, Twist, Vector3
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    msg = MultiDOFJointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 9, 10, frame_id
    msg.joint_names = names
    for k in range(3):
        point = MultiDOFJointTrajectoryPoint()
        point.transforms = [Transform(translation=Vector3(x=0.1 * k, y=0.2, z=0.3),
                                      rotation=Quaternion(x=0.0, y=0.1, z=0.2, w=0.97))] * (k % 2 + 1)
        point.velocities = [Twist(linear=Vector3(x=1.0), angular=Vector3(y=2.0, z=3.0 + k))] if k else []
        point.accelerations = [Twist(angular=Vector3(z=-1.0))] * k
        point.time_from_start.sec, point.time_from_start.nanosec = k, 10_000_000 * k
        msg.points.append(point)
    data = serialize_message(msg)
    stamp, frame, joint_names, points = cdr.read_multi_dof_joint_trajectory(data)
    assert stamp == (9, 10) and frame == frame_id and list(joint_names) == names and len(points) == 3
    for k, p in enumerate(points):
        assert len(p.transforms) == k % 2 + 1
        assert p.transforms[0] == pytest.approx((0.1 * k, 0.2, 0.3, 0.0, 0.1, 0.2, 0.97))
        assert p.velocities == (((1.0, 0.0, 0.0, 0.0, 2.0, 3.0 + k),) if k else ())
        assert p.accelerations == ((0.0, 0.0, 0.0, 0.0, 0.0, -1.0),) * k
        assert p.time_from_start == (k, 10_000_000 * k)
    with pytest.raises(cdr.CdrError, match='truncated at points'):
        cdr.read_multi_dof_joint_trajectory(data[:-12])


@pytest.mark.parametrize('frame_id', FRAME_IDS[:5])
@pytest.mark.parametrize('names', [[], ['base'], ['a', 'bcd']])
def test_multi_dof_joint_trajectory(frame_id: str, names: list[str]) -> None:
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    points = [cdr.TrajectoryPoint(transforms=((0.1 * k, 0.2, -0.3, 0.0, 0.1, 0.2, 0.97),) * (k % 2 + 1),
                                  velocities=((1.0, 0.0, 0.0, 0.0, 2.0, 3.0 + k),) if k else (),
                                  accelerations=((0.0, 0.0, 0.0, 0.0, 0.0, -1.0),) * k,
                                  time_from_start=(k, 10_000_000 * k)) for k in range(4)]
    data = cdr.multi_dof_joint_trajectory(-2, 11, frame_id, names, points)
    msg = deserialize_message(data, MultiDOFJointTrajectory)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (-2, 11, frame_id)
    assert list(msg.joint_names) == names and len(msg.points) == 4
    for k, point in enumerate(msg.points):
        tf = point.transforms
        assert [(t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y, t.rotation.z,
                 t.rotation.w) for t in tf] == list(points[k].transforms)
        for got, want in ((point.velocities, points[k].velocities),
                          (point.accelerations, points[k].accelerations)):
            assert [(v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z)
                    for v in got] == list(want)
        assert (point.time_from_start.sec, point.time_from_start.nanosec) == (k, 10_000_000 * k)
    assert cdr.read_multi_dof_joint_trajectory(data) == ((-2, 11), frame_id, tuple(names), tuple(points))
    assert len(data) == len(serialize_message(msg))     # rclpy's padding bytes are not zeroed: lengths only
    bad = cdr.TrajectoryPoint(((0.0,) * 6,), (), (), (0, 0))
    with pytest.raises(cdr.CdrError, match=r'points\[0\]\.transforms: 7 values'):
        cdr.multi_dof_joint_trajectory(0, 0, '', [], [bad])


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_point_stamped_and_read_vector3_stamped_of_rclpys_bytes(frame_id: str) -> None:
    from geometry_msgs.msg import PointStamped

    p = deserialize_message(cdr.point_stamped(3, 4, frame_id, 1.5, -2.5, 314.0), PointStamped)
    assert (p.header.stamp.sec, p.header.stamp.nanosec, p.header.frame_id) == (3, 4, frame_id)
    assert (p.point.x, p.point.y, p.point.z) == (1.5, -2.5, 314.0)
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = -5, 6, frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = 0.25, math.nan, -1e-300
    v = cdr.read_vector3_stamped(serialize_message(msg))
    assert (v.sec, v.nanosec, v.frame_id, v.x, v.z) == (-5, 6, frame_id, 0.25, -1e-300) and math.isnan(v.y)


def test_read_bool_of_rclpys_bytes() -> None:
    assert cdr.read_bool(serialize_message(Bool(data=True))) is True
    assert cdr.read_bool(serialize_message(Bool(data=False))) is False


@pytest.mark.parametrize('frame_id', FRAME_IDS[:5])
@pytest.mark.parametrize('names', [[], ['pan'], ['pan', 'tilt'], ['pan_camera', 'tilt_camera', 'pan_joint']])
def test_read_joint_state_of_rclpys_bytes(frame_id: str, names: list[str]) -> None:
    n = len(names)
    msg = JointState(name=names, position=[0.5 * i for i in range(n)], velocity=[-1.0 * i for i in range(n)],
                     effort=[2.0] * min(n, 1))
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 9, 10, frame_id
    js = cdr.read_joint_state(serialize_message(msg))
    assert (js.sec, js.nanosec, js.frame_id, js.name) == (9, 10, frame_id, tuple(names))
    assert js.position == tuple(msg.position) and js.velocity == tuple(msg.velocity)
    assert js.effort == tuple(msg.effort)


@pytest.mark.parametrize('reader, data, where', [
    (cdr.read_bool, b'', 'not little-endian CDR'),
    (cdr.read_bool, b'\x00\x01\x00\x00', 'truncated at data'),
    (cdr.read_vector3_stamped, b'\x00\x00\x00\x00' + bytes(40), 'not little-endian CDR'),
    (cdr.read_vector3_stamped, cdr.header(1, 2, 'cam'), 'truncated at vector'),
    (cdr.read_vector3_stamped, cdr.header(1, 2, 'cam')[:14], 'truncated at header.frame_id'),
    (cdr.read_joint_state, cdr.header(1, 2, ''), 'truncated at name length'),
    (cdr.read_joint_state, cdr.joint_state(1, 2, '', ['pan'], [1.0], [], [])[:-4], 'truncated at effort'),
    (cdr.read_joint_state, cdr.joint_state(1, 2, '', ['pan'], [], [], [])[:30], 'truncated at name\\[0\\]'),
])
def test_readers_refuse_malformed_bytes_with_the_field(reader, data: bytes, where: str) -> None:
    with pytest.raises(cdr.CdrError, match=where):
        reader(data)
