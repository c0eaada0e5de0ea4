"""CDR (XCDR1, little endian) bytes of the few message types on the project's hot paths, and an Image reader.

rclpy turns a Python message into its C struct field by field before Fast DDS serialises it, and the other
way round on receipt: about 40–50 µs to build a ``Vector3Stamped`` or ``Float64MultiArray`` object and
another 100–150 µs inside ``publish`` on these machines, twice per hop on the image → command path
(``docs/latency.md``). A publisher of the message's type also takes the serialised bytes
(``publisher.publish(data: bytes)``), and a ``raw=True`` subscription hands them over as they came: these
functions write and read those bytes directly. Each writer's output deserialises with rclpy to the message
with the same field values (``test/test_cdr.py`` checks every field, alignment cases included).

The encoding is the one ROS 2 uses over DDS: a 4-byte encapsulation header ``00 01 00 00`` (CDR, little
endian), then the fields in order, each aligned to its own size relative to the end of that header;
strings are a uint32 length counting the terminating NUL, the bytes, the NUL; sequences a uint32 count and
the elements.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    'CdrError',
    'ImageView',
    'JointStateView',
    'TrajectoryPoint',
    'Vector3StampedView',
    'bool_msg',
    'clock',
    'float64_multi_array',
    'header',
    'image',
    'joint_state',
    'multi_dof_joint_trajectory',
    'point_stamped',
    'read_bool',
    'read_float64_multi_array',
    'read_image',
    'read_joint_state',
    'read_multi_dof_joint_trajectory',
    'read_stamp',
    'read_vector3_stamped',
    'vector3_stamped',
]

_ENCAPSULATION = b'\x00\x01\x00\x00'
_PAD = b'\x00' * 8


class CdrError(ValueError):
    """Bytes that are not a well-formed message of the expected type (the message says where)."""


class _Writer:
    """Appends aligned CDR primitives to a buffer."""

    __slots__ = ('parts', 'size')

    def __init__(self) -> None:
        self.parts: list[bytes] = [_ENCAPSULATION]
        self.size = 0                                  # bytes after the encapsulation header

    def _align(self, n: int) -> None:
        pad = -self.size % n
        if pad:
            self.parts.append(_PAD[:pad])
            self.size += pad

    def raw(self, data: bytes, alignment: int = 1) -> None:
        self._align(alignment)
        self.parts.append(data)
        self.size += len(data)

    def pack(self, fmt: str, *values: float | int, alignment: int) -> None:
        self.raw(struct.pack('<' + fmt, *values), alignment)

    def string(self, text: str) -> None:
        data = text.encode('utf-8')
        self.pack('I', len(data) + 1, alignment=4)
        self.raw(data + b'\x00')

    def stamp(self, sec: int, nanosec: int) -> None:
        self.pack('iI', sec, nanosec, alignment=4)

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.stamp(sec, nanosec)
        self.string(frame_id)

    def doubles(self, values: Sequence[float]) -> None:
        n = len(values)
        self.pack('I', n, alignment=4)
        if n:
            self.pack(f'{n}d', *values, alignment=8)

    def getvalue(self) -> bytes:
        return b''.join(self.parts)


def header(sec: int, nanosec: int, frame_id: str = '') -> bytes:
    """``std_msgs/Header``: stamp (s, ns) and frame_id."""
    w = _Writer()
    w.header(sec, nanosec, frame_id)
    return w.getvalue()


def bool_msg(value: bool) -> bytes:
    """``std_msgs/Bool``."""
    return _ENCAPSULATION + (b'\x01' if value else b'\x00')


def clock(sec: int, nanosec: int) -> bytes:
    """``rosgraph_msgs/Clock``: the time (s, ns)."""
    w = _Writer()
    w.stamp(sec, nanosec)
    return w.getvalue()


def float64_multi_array(values: Sequence[float]) -> bytes:
    """``std_msgs/Float64MultiArray`` with an empty layout (no dims, data_offset 0) and ``data = values``."""
    w = _Writer()
    w.pack('II', 0, 0, alignment=4)                   # layout.dim: empty sequence; layout.data_offset
    w.doubles(values)
    return w.getvalue()


def vector3_stamped(sec: int, nanosec: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """``geometry_msgs/Vector3Stamped``."""
    w = _Writer()
    w.header(sec, nanosec, frame_id)
    w.pack('3d', x, y, z, alignment=8)
    return w.getvalue()


def point_stamped(sec: int, nanosec: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """``geometry_msgs/PointStamped`` (its layout is ``Vector3Stamped``'s: a header and three doubles)."""
    return vector3_stamped(sec, nanosec, frame_id, x, y, z)


def joint_state(sec: int, nanosec: int, frame_id: str, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float]) -> bytes:
    """``sensor_msgs/JointState``."""
    w = _Writer()
    w.header(sec, nanosec, frame_id)
    w.pack('I', len(names), alignment=4)
    for name in names:
        w.string(name)
    w.doubles(position)
    w.doubles(velocity)
    w.doubles(effort)
    return w.getvalue()


def image(sec: int, nanosec: int, frame_id: str, height: int, width: int, encoding: str, is_bigendian: bool,
          step: int, data: bytes) -> bytes:
    """``sensor_msgs/Image`` (``data``: the pixel rows, ``height * step`` bytes)."""
    w = _Writer()
    w.header(sec, nanosec, frame_id)
    w.pack('II', height, width, alignment=4)
    w.string(encoding)
    w.pack('B', 1 if is_bigendian else 0, alignment=1)
    w.pack('II', step, len(data), alignment=4)
    w.raw(data)
    return w.getvalue()


@dataclass(frozen=True)
class ImageView:
    """The fields of a serialised ``sensor_msgs/Image``; ``data`` is a view into the received bytes."""

    sec: int
    nanosec: int
    frame_id: str
    height: int
    width: int
    encoding: str
    is_bigendian: bool
    step: int
    data: memoryview


class _Reader:
    __slots__ = ('buf', 'pos', 'what')

    def __init__(self, buf: bytes | memoryview, what: str) -> None:
        self.buf = memoryview(buf)
        self.what = what
        if len(self.buf) < 4 or bytes(self.buf[:2]) != b'\x00\x01':
            raise CdrError(f'{what}: not little-endian CDR (encapsulation {bytes(self.buf[:4]).hex()!r})')
        self.pos = 4

    def _take(self, n: int, alignment: int, field: str) -> memoryview:
        self.pos += -(self.pos - 4) % alignment
        end = self.pos + n
        if end > len(self.buf):
            raise CdrError(f'{self.what}: truncated at {field} ({len(self.buf)} bytes, {end} needed)')
        out = self.buf[self.pos:end]
        self.pos = end
        return out

    def unpack(self, fmt: str, size: int, field: str) -> tuple:
        return struct.unpack('<' + fmt, self._take(size, min(size, 8) if len(fmt) == 1 else 4, field))

    def string(self, field: str) -> str:
        (n,) = self.unpack('I', 4, field)
        if n == 0:
            return ''
        data = self._take(n, 1, field)
        if data[-1] != 0:
            raise CdrError(f'{self.what}: {field} is not NUL-terminated')
        try:
            return bytes(data[:-1]).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise CdrError(f'{self.what}: {field} is not UTF-8') from exc


def read_stamp(data: bytes | memoryview) -> tuple[int, int]:
    """The ``header.stamp`` (s, ns) of any serialised message that starts with a ``std_msgs/Header``."""
    if len(data) < 12:
        raise CdrError(f'stamped message: {len(data)} bytes, 12 needed for the stamp')
    return struct.unpack_from('<iI', data, 4)


def read_image(data: bytes | memoryview) -> ImageView:
    """The fields of a serialised ``sensor_msgs/Image``, without copying the pixels.

    Raises:
        CdrError: not little-endian CDR, truncated, or the pixel sequence shorter than it says.
    """
    r = _Reader(data, 'sensor_msgs/Image')
    sec, nanosec = r.unpack('iI', 8, 'header.stamp')
    frame_id = r.string('header.frame_id')
    height, width = r.unpack('II', 8, 'height/width')
    encoding = r.string('encoding')
    (big,) = r.unpack('B', 1, 'is_bigendian')
    (step,) = r.unpack('I', 4, 'step')
    (n,) = r.unpack('I', 4, 'data length')
    pixels = r._take(n, 1, 'data')
    return ImageView(sec, nanosec, frame_id, height, width, encoding, bool(big), step, pixels)


@dataclass(frozen=True)
class TrajectoryPoint:
    """One ``trajectory_msgs/MultiDOFJointTrajectoryPoint``, its entries as tuples of floats.

    ``transforms``: (tx, ty, tz, qx, qy, qz, qw) per joint; ``velocities`` and ``accelerations``:
    (linear x, y, z, angular x, y, z) per joint; ``time_from_start``: (s, ns).
    """

    transforms: tuple[tuple[float, ...], ...]
    velocities: tuple[tuple[float, ...], ...]
    accelerations: tuple[tuple[float, ...], ...]
    time_from_start: tuple[int, int]


Trajectory = tuple[tuple[int, int], str, tuple[str, ...], tuple[TrajectoryPoint, ...]]


def multi_dof_joint_trajectory(sec: int, nanosec: int, frame_id: str, names: Sequence[str],
                               points: Sequence[TrajectoryPoint]) -> bytes:
    """``trajectory_msgs/MultiDOFJointTrajectory`` of ``points`` (the layout :class:`TrajectoryPoint` states).

    Raises:
        CdrError: a transform of other than 7 values, or a velocity or acceleration of other than 6.
    """
    w = _Writer()
    w.header(sec, nanosec, frame_id)
    w.pack('I', len(names), alignment=4)
    for name in names:
        w.string(name)
    w.pack('I', len(points), alignment=4)
    for k, point in enumerate(points):
        fields = (('transforms', point.transforms, 7), ('velocities', point.velocities, 6),
                  ('accelerations', point.accelerations, 6))
        for field, entries, width in fields:
            w.pack('I', len(entries), alignment=4)
            if entries:
                if any(len(entry) != width for entry in entries):
                    raise CdrError(f'points[{k}].{field}: {width} values per entry expected')
                w.pack(f'{width * len(entries)}d', *(x for entry in entries for x in entry), alignment=8)
        w.pack('iI', *point.time_from_start, alignment=4)
    return w.getvalue()


def read_multi_dof_joint_trajectory(data: bytes | memoryview) -> Trajectory:
    """A serialised ``trajectory_msgs/MultiDOFJointTrajectory``: (stamp (s, ns), frame_id, names, points).

    Raises:
        CdrError: not little-endian CDR, or truncated anywhere (the message names the field).
    """
    r = _Reader(data, 'trajectory_msgs/MultiDOFJointTrajectory')
    stamp = r.unpack('iI', 8, 'header.stamp')
    frame_id = r.string('header.frame_id')
    (n_names,) = r.unpack('I', 4, 'joint_names length')
    names = tuple(r.string(f'joint_names[{i}]') for i in range(n_names))
    (n_points,) = r.unpack('I', 4, 'points length')
    points = []
    for k in range(n_points):
        entries = []
        for field, width in (('transforms', 7), ('velocities', 6), ('accelerations', 6)):
            (n,) = r.unpack('I', 4, f'points[{k}].{field} length')
            if n:
                flat = struct.unpack(f'<{n * width}d', r._take(8 * n * width, 8, f'points[{k}].{field}'))
                entries.append(tuple(flat[i * width:(i + 1) * width] for i in range(n)))
            else:
                entries.append(())
        sec, nanosec = r.unpack('iI', 8, f'points[{k}].time_from_start')
        points.append(TrajectoryPoint(entries[0], entries[1], entries[2], (sec, nanosec)))
    return (stamp[0], stamp[1]), frame_id, names, tuple(points)


def read_bool(data: bytes | memoryview) -> bool:
    """A serialised ``std_msgs/Bool``.

    Raises:
        CdrError: not little-endian CDR, or no value byte.
    """
    r = _Reader(data, 'std_msgs/Bool')
    (value,) = r.unpack('B', 1, 'data')
    return value != 0


def read_float64_multi_array(data: bytes | memoryview) -> tuple[float, ...]:
    """The ``data`` of a serialised ``std_msgs/Float64MultiArray`` (its layout is read past, not kept).

    Raises:
        CdrError: not little-endian CDR, or truncated anywhere (the message names the field).
    """
    r = _Reader(data, 'std_msgs/Float64MultiArray')
    (n_dims,) = r.unpack('I', 4, 'layout.dim length')
    for i in range(n_dims):
        r.string(f'layout.dim[{i}].label')
        r.unpack('II', 8, f'layout.dim[{i}].size')
    r.unpack('I', 4, 'layout.data_offset')
    (n,) = r.unpack('I', 4, 'data length')
    return struct.unpack(f'<{n}d', r._take(8 * n, 8, 'data')) if n else ()


@dataclass(frozen=True, slots=True)
class Vector3StampedView:
    """The fields of a serialised ``geometry_msgs/Vector3Stamped`` (or ``PointStamped``)."""

    sec: int
    nanosec: int
    frame_id: str
    x: float
    y: float
    z: float


def read_vector3_stamped(data: bytes | memoryview) -> Vector3StampedView:
    """A serialised ``geometry_msgs/Vector3Stamped``.

    Raises:
        CdrError: not little-endian CDR, or truncated (the message names the field).
    """
    r = _Reader(data, 'geometry_msgs/Vector3Stamped')
    sec, nanosec = r.unpack('iI', 8, 'header.stamp')
    frame_id = r.string('header.frame_id')
    x, y, z = struct.unpack('<3d', r._take(24, 8, 'vector'))
    return Vector3StampedView(sec, nanosec, frame_id, x, y, z)


@dataclass(frozen=True, slots=True)
class JointStateView:
    """The fields of a serialised ``sensor_msgs/JointState``; the arrays as tuples of floats."""

    sec: int
    nanosec: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def read_joint_state(data: bytes | memoryview) -> JointStateView:
    """A serialised ``sensor_msgs/JointState``.

    Raises:
        CdrError: not little-endian CDR, or truncated anywhere (the message names the field).
    """
    r = _Reader(data, 'sensor_msgs/JointState')
    sec, nanosec = r.unpack('iI', 8, 'header.stamp')
    frame_id = r.string('header.frame_id')
    (n_names,) = r.unpack('I', 4, 'name length')
    names = tuple(r.string(f'name[{i}]') for i in range(n_names))
    arrays = []
    for field in ('position', 'velocity', 'effort'):
        (n,) = r.unpack('I', 4, f'{field} length')
        arrays.append(struct.unpack(f'<{n}d', r._take(8 * n, 8, field)) if n else ())
    return JointStateView(sec, nanosec, frame_id, names, *arrays)
