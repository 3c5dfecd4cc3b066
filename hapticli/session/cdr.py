"""CDR encoders (and readers) for the messages a recording writes at the sensor and joint rates.

mcap_ros2 encodes a message by walking its parsed definition field by field in Python, about 40 us for
a sensor_msgs/Imu; a session writes five such messages per 10 ms, so on the lock-step bench that was a
tenth of a recording's CPU, and loading them back through rosbags' deserialisers took two thirds of
load_session's time. These messages have a fixed layout, so each is a few struct calls here.
The bytes are exactly what mcap_ros2 writes (tests/test_session_files.py checks it field for field), so
every ROS 2 reader decodes them the same way.

CDR (XCDR1, little-endian, "cdr" in MCAP): a 4-byte encapsulation header, then each primitive aligned to
its own size counted from the end of that header; a string is a u32 length (NUL included), its bytes and
the NUL; a sequence is a u32 count and its elements; fixed arrays have no count.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE
_ZEROS9 = (0.0,) * 9  # a covariance left unknown (sensor_msgs/Imu: all zero)
_U32 = struct.Struct("<I")


class _Buffer:
    """A CDR payload being written: alignment is counted from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.parts: list[bytes] = [ENCAPSULATION]
        self.size = 0  # bytes after the encapsulation header

    def align(self, n: int) -> None:
        pad = -self.size % n
        if pad:
            self.parts.append(b"\x00" * pad)
            self.size += pad

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.size += len(data)

    def u32(self, value: int) -> None:
        self.align(4)
        self.raw(_U32.pack(value))

    def string(self, text: str) -> None:
        data = text.encode() + b"\x00"
        self.u32(len(data))
        self.raw(data)

    def stamp(self, ns: int) -> None:
        """builtin_interfaces/Time: i32 sec, u32 nanosec."""
        self.align(4)
        self.raw(struct.pack("<iI", ns // 1_000_000_000, ns % 1_000_000_000))

    def header(self, ns: int, frame_id: str) -> None:
        """std_msgs/Header: stamp, frame_id."""
        self.stamp(ns)
        self.string(frame_id)

    def doubles(self, values: Sequence[float]) -> None:
        """A fixed array (or a struct) of float64."""
        if len(values):
            self.align(8)
            self.raw(struct.pack(f"<{len(values)}d", *values))

    def double_sequence(self, values: Sequence[float]) -> None:
        self.u32(len(values))
        self.doubles(values)

    def getvalue(self) -> bytes:
        return b"".join(self.parts)


def imu(
    ns: int,
    frame_id: str,
    orientation_xyzw: Sequence[float],
    angular_velocity: Sequence[float],
    acceleration: Sequence[float],
) -> bytes:
    """sensor_msgs/msg/Imu with every covariance zero (unknown)."""
    b = _Buffer()
    b.header(ns, frame_id)
    b.doubles(
        (
            *map(float, orientation_xyzw),
            *_ZEROS9,
            *map(float, angular_velocity),
            *_ZEROS9,
            *map(float, acceleration),
            *_ZEROS9,
        )
    )
    return b.getvalue()


def vector3_stamped(ns: int, frame_id: str, vector: Sequence[float]) -> bytes:
    """geometry_msgs/msg/Vector3Stamped."""
    b = _Buffer()
    b.header(ns, frame_id)
    b.doubles(tuple(map(float, vector)))
    return b.getvalue()


def joint_state(ns: int, names: Sequence[str], position: Sequence[float], velocity: Sequence[float]) -> bytes:
    """sensor_msgs/msg/JointState with an empty frame_id and no efforts."""
    b = _Buffer()
    b.header(ns, "")
    b.u32(len(names))
    for name in names:
        b.string(name)
    b.double_sequence(tuple(map(float, position)))
    b.double_sequence(tuple(map(float, velocity)))
    b.double_sequence(())
    return b.getvalue()


def float64(value: float) -> bytes:
    """std_msgs/msg/Float64."""
    return ENCAPSULATION + struct.pack("<d", float(value))


def tf_message(ns: int, transforms: Sequence[tuple[str, str, Sequence[float], Sequence[float]]]) -> bytes:
    """tf2_msgs/msg/TFMessage: (parent, child, xyz, quaternion xyzw) per transform, all stamped ns."""
    b = _Buffer()
    b.u32(len(transforms))
    for parent, child, xyz, quat in transforms:
        b.header(ns, parent)
        b.string(child)
        b.doubles((*map(float, xyz), *map(float, quat)))
    return b.getvalue()


# -- reading: the same layouts back, as light attribute views (what load_session reads of a message) -----


class Time(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Time
    frame_id: str


class Vector3(NamedTuple):
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Imu(NamedTuple):
    header: Header
    orientation: Quaternion
    orientation_covariance: tuple[float, ...]  # (9,); element 0 = -1: no orientation (sensor_msgs/Imu)
    angular_velocity: Vector3
    linear_acceleration: Vector3


class Vector3Stamped(NamedTuple):
    header: Header
    vector: Vector3


class JointState(NamedTuple):
    header: Header
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]


_HEAD = struct.Struct("<iII")  # a header's stamp and the length of its frame_id
_IMU_BODY = struct.Struct("<4d9d3d9d3d9d")
_VECTOR = struct.Struct("<3d")


def _payload(data: bytes) -> memoryview:
    if data[:4] != ENCAPSULATION:
        raise ValueError(f"not little-endian CDR (encapsulation {bytes(data[:4]).hex()})")
    return memoryview(data)[4:]


def _header(m: memoryview) -> tuple[Header, int]:
    """The std_msgs/Header at the payload's start, and the offset after it."""
    sec, nanosec, n = _HEAD.unpack_from(m, 0)
    return Header(Time(sec, nanosec), bytes(m[12 : 11 + n]).decode()), 12 + n


def _aligned(pos: int, n: int) -> int:
    return pos + -pos % n


def read_imu(data: bytes) -> Imu:
    """sensor_msgs/msg/Imu (of the covariances only the orientation's is kept: it says whether there is one)."""
    m = _payload(data)
    header, pos = _header(m)
    v = _IMU_BODY.unpack_from(m, _aligned(pos, 8))
    return Imu(header, Quaternion(*v[0:4]), v[4:13], Vector3(*v[13:16]), Vector3(*v[25:28]))


def read_vector3_stamped(data: bytes) -> Vector3Stamped:
    """geometry_msgs/msg/Vector3Stamped."""
    m = _payload(data)
    header, pos = _header(m)
    return Vector3Stamped(header, Vector3(*_VECTOR.unpack_from(m, _aligned(pos, 8))))


def read_joint_state(data: bytes) -> JointState:
    """sensor_msgs/msg/JointState (efforts are not kept: ours are empty)."""
    m = _payload(data)
    header, pos = _header(m)
    pos = _aligned(pos, 4)
    (count,) = _U32.unpack_from(m, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos = _aligned(pos, 4)
        (n,) = _U32.unpack_from(m, pos)
        names.append(bytes(m[pos + 4 : pos + 3 + n]).decode())
        pos += 4 + n
    arrays = []
    for _ in range(2):  # position, velocity
        pos = _aligned(pos, 4)
        (n,) = _U32.unpack_from(m, pos)
        pos = _aligned(pos + 4, 8) if n else pos + 4
        arrays.append(struct.unpack_from(f"<{n}d", m, pos))
        pos += 8 * n
    return JointState(header, tuple(names), arrays[0], arrays[1])


READERS = {  # ROS 2 type -> reader of our layout
    "sensor_msgs/msg/Imu": read_imu,
    "geometry_msgs/msg/Vector3Stamped": read_vector3_stamped,
    "sensor_msgs/msg/JointState": read_joint_state,
}
