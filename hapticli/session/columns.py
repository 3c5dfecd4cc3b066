"""Columns: one topic of fixed-layout CDR messages decoded all at once into arrays.

A 100-ray session holds about 185,000 IMU and joint-state messages; decoding them one by one into Python
objects was two thirds of load_session's time. The messages hapticli writes on one topic share their
layout byte for byte except for the stamp and the values (the same frame_id, the same joint names), so a
topic's payloads are decoded as one (N, L) byte matrix: the layout is read from the first message by the
CDR rules of session/cdr.py's readers, every other message must have exactly the same bytes outside its
stamp and value fields, and the values are then read at fixed offsets. A topic that does not keep to one
layout is not decoded here (None): the caller decodes it message by message, as before.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hapticli.session.cdr import ENCAPSULATION
from hapticli.session.recording import Message
from hapticli.session.schema import stamp_ns

_U32 = struct.Struct("<I")
_BASE = len(ENCAPSULATION)  # CDR aligns each primitive counted from the end of the encapsulation header


@dataclass
class Columns:
    """A topic's messages as arrays, in file order."""

    stamp_ns: np.ndarray  # (N,) int64, the header stamps
    sequence: np.ndarray  # (N,) int64, MCAP's sequence field (hapticli: the BNO055 frame counter)
    log_time: np.ndarray  # (N,) int64 ns
    values: dict[str, np.ndarray]  # field name -> (N, k) float64
    names: tuple[str, ...] = field(default=())  # sensor_msgs/JointState: the joint names of every message


Field = tuple[str, int, int]  # (name, byte offset in the message, number of float64); name "" is not kept
Layout = tuple[list[Field], tuple[str, ...], int]  # fields, joint names, message length


def _aligned(pos: int, n: int) -> int:
    return pos + -pos % n


def _u32(row: bytes, pos: int) -> int | None:
    """The u32 at payload offset `pos` (aligned to 4), or None past the end."""
    pos = _aligned(pos, 4)
    if _BASE + pos + 4 > len(row):
        return None
    return _U32.unpack_from(row, _BASE + pos)[0]


def _header_end(row: bytes) -> int | None:
    """The payload offset after the std_msgs/Header at the start (stamp, frame_id)."""
    n = _u32(row, 8)
    return None if n is None else 12 + n


def _doubles(pos: int, count: int) -> tuple[int, int]:
    """(byte offset in the message, payload offset after) of `count` float64 at payload offset `pos`."""
    start = _aligned(pos, 8) if count else pos
    return _BASE + start, start + 8 * count


def _imu_layout(row: bytes) -> Layout | None:
    end = _header_end(row)
    if end is None:
        return None
    body, after = _doubles(end, 37)  # orientation, its covariance, angular velocity, its, acceleration, its
    fields = [
        ("orientation", body, 4),
        ("", body + 32, 9),
        ("angular_velocity", body + 104, 3),
        ("", body + 128, 9),
        ("linear_acceleration", body + 200, 3),
        ("", body + 224, 9),
    ]
    return fields, (), _BASE + after


def _vector3_layout(row: bytes) -> Layout | None:
    end = _header_end(row)
    if end is None:
        return None
    at, after = _doubles(end, 3)
    return [("vector", at, 3)], (), _BASE + after


def _joint_state_layout(row: bytes) -> Layout | None:
    pos = _header_end(row)
    count = None if pos is None else _u32(row, pos)
    if count is None or count > len(row):
        return None
    pos = _aligned(pos, 4) + 4
    names = []
    for _ in range(count):
        n = _u32(row, pos)
        if not n:
            return None
        pos = _aligned(pos, 4) + 4
        try:
            names.append(row[_BASE + pos : _BASE + pos + n - 1].decode())
        except UnicodeDecodeError:
            return None
        pos += n
    fields = []
    for name in ("position", "velocity", ""):  # the efforts are not kept
        n = _u32(row, pos)
        if n is None or (name and n != count):
            return None
        at, pos = _doubles(_aligned(pos, 4) + 4, n)
        fields.append((name, at, n))
    return fields, tuple(names), _BASE + pos


LAYOUTS: dict[str, Callable[[bytes], Layout | None]] = {  # ROS 2 type -> the layout of one of its messages
    "sensor_msgs/msg/Imu": _imu_layout,
    "geometry_msgs/msg/Vector3Stamped": _vector3_layout,
    "sensor_msgs/msg/JointState": _joint_state_layout,
}


def decode_columns(
    msgtype: str, payloads: Sequence[bytes], sequence: Sequence[int], log_time: Sequence[int]
) -> Columns | None:
    """The messages of one topic as Columns, or None when they do not all share one layout of `msgtype`
    (then the caller decodes them one by one)."""
    layout_of = LAYOUTS.get(msgtype)
    if layout_of is None or not payloads or payloads[0][:_BASE] != ENCAPSULATION:
        return None
    layout = layout_of(payloads[0])
    if layout is None or layout[2] != len(payloads[0]):
        return None
    fields, names, size = layout
    if any(len(p) != size for p in payloads):
        return None
    rows = np.frombuffer(b"".join(payloads), np.uint8).reshape(len(payloads), size)
    fixed = np.ones(size, bool)
    fixed[_BASE : _BASE + 8] = False  # the stamp
    for _, at, count in fields:
        fixed[at : at + 8 * count] = False
    if not (rows[:, fixed] == rows[0, fixed]).all():
        return None
    sec = rows[:, _BASE : _BASE + 4].copy().view("<i4")[:, 0].astype(np.int64)
    nanosec = rows[:, _BASE + 4 : _BASE + 8].copy().view("<u4")[:, 0].astype(np.int64)
    return Columns(
        stamp_ns=sec * 1_000_000_000 + nanosec,
        sequence=np.asarray(sequence, np.int64),
        log_time=np.asarray(log_time, np.int64),
        values={name: rows[:, at : at + 8 * count].copy().view("<f8") for name, at, count in fields if name},
        names=names,
    )


def columns_of(messages: Sequence[Message], msgtype: str) -> Columns:
    """Columns of sensor_msgs/Imu or geometry_msgs/Vector3Stamped messages (`msgtype`) decoded one by one
    (a bag, or a topic that does not keep to one layout)."""
    ms = [m.msg for m in messages]
    if msgtype == "geometry_msgs/msg/Vector3Stamped":
        values = {"vector": np.array([(v.x, v.y, v.z) for v in (m.vector for m in ms)], float).reshape(-1, 3)}
    else:
        values = {
            "orientation": np.array([(q.x, q.y, q.z, q.w) for q in (m.orientation for m in ms)], float).reshape(-1, 4)
        }
        for name in ("angular_velocity", "linear_acceleration"):
            values[name] = np.array([(v.x, v.y, v.z) for v in (getattr(m, name) for m in ms)], float).reshape(-1, 3)
    return Columns(
        stamp_ns=np.array([stamp_ns(m.header.stamp) for m in ms], np.int64),
        sequence=np.array([m.sequence for m in messages], np.int64),
        log_time=np.array([m.log_time for m in messages], np.int64),
        values=values,
    )
