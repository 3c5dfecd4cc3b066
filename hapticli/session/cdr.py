"""CDR encoders for the messages a recording writes at the sensor and joint rates.

mcap_ros2 encodes a message by walking its parsed definition field by field in Python, about 40 us for
a sensor_msgs/Imu; a session writes five such messages per 10 ms, so on the lock-step bench that was a
tenth of a recording's CPU. These messages have a fixed layout, so each is a few struct.pack calls here.
The bytes are exactly what mcap_ros2 writes (tests/test_session_files.py checks it field for field), so
every ROS 2 reader decodes them the same way.

CDR (XCDR1, little-endian, "cdr" in MCAP): a 4-byte encapsulation header, then each primitive aligned to
its own size counted from the end of that header; a string is a u32 length (NUL included), its bytes and
the NUL; a sequence is a u32 count and its elements; fixed arrays have no count.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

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


def imu(ns: int, frame_id: str, orientation_xyzw: Sequence[float], angular_velocity: Sequence[float],
        acceleration: Sequence[float]) -> bytes:  # fmt: skip
    """sensor_msgs/msg/Imu with every covariance zero (unknown)."""
    b = _Buffer()
    b.header(ns, frame_id)
    b.doubles((*map(float, orientation_xyzw), *_ZEROS9, *map(float, angular_velocity), *_ZEROS9,
               *map(float, acceleration), *_ZEROS9))  # fmt: skip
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


def tf_message(ns: int, transforms: Sequence[tuple[str, str, Sequence[float], Sequence[float]]]) -> bytes:
    """tf2_msgs/msg/TFMessage: (parent, child, xyz, quaternion xyzw) per transform, all stamped ns."""
    b = _Buffer()
    b.u32(len(transforms))
    for parent, child, xyz, quat in transforms:
        b.header(ns, parent)
        b.string(child)
        b.doubles((*map(float, xyz), *map(float, quat)))
    return b.getvalue()
