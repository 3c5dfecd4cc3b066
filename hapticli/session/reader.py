"""load_session: THE way the rest of hapticli reads a session file, into numpy arrays per topic.

Decoding uses mcap_ros2's CDR decoder with the definitions stored in the file. A file without its footer
(a recorder that was killed) is refused with a pointer to `hapticli recover`, instead of silently
reading a prefix of it.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import zstandard
from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import get_typestore

from hapticli.config.arm import ArmConfig, arm_from_text
from hapticli.errors import InputError
from hapticli.hardware.bno055_frame import unwrap_sequence
from hapticli.session import cdr, schema
from hapticli.session.events import Event, decode_message
from hapticli.session.schema import Topic, stamp_ns

MAGIC = b"\x89MCAP0\r\n"
# What a torn or corrupt record raises while being read, decompressed or decoded (lz4: RuntimeError).
UNREADABLE = (McapError, struct.error, ValueError, RuntimeError, EOFError, zstandard.ZstdError)


@dataclass
class JointStates:
    t: np.ndarray  # (N,) s
    names: tuple[str, ...]
    position: np.ndarray  # (N, J) rad
    velocity: np.ndarray  # (N, J) rad/s


@dataclass
class ImuSeries:
    t: np.ndarray  # (N,) s
    orientation: np.ndarray  # (N, 4) xyzw, in the sensor's own earth frame
    angular_velocity: np.ndarray  # (N, 3) rad/s
    linear_acceleration: np.ndarray  # (N, 3) m/s^2, gravity-compensated
    gravity: np.ndarray  # (N, 3) m/s^2
    calibration: np.ndarray  # (N, 4) int: sys, gyro, accel, mag (0..3)
    seq: np.ndarray  # (N,) int: the frames' u16 sequence numbers


@dataclass
class GroundTruth:
    t_make: np.ndarray  # (M,) s
    t_break: np.ndarray  # (M,) s
    point: np.ndarray  # (M, 3) m, base frame
    normal: np.ndarray  # (M, 3) unit, base frame


@dataclass
class Session:
    path: Path
    joints: JointStates | None  # None only when not required and absent; likewise imu
    imu: ImuSeries | None
    ground_truth: GroundTruth | None
    events: list[Event]  # in time order
    metadata: dict[str, dict[str, str]]
    reference_mesh: bytes | None
    lost_frames: int
    topics: dict[str, int] = field(default_factory=dict)  # message count of every topic in the file

    def arm(self) -> ArmConfig:
        """The arm the session was recorded with (its file's text is in the metadata)."""
        text = self.metadata.get("arm", {}).get("toml")
        if text is None:
            raise InputError(f"{self.path}: no arm file in the metadata (record 'arm', key 'toml')")
        return arm_from_text(text, f"{self.path}: arm metadata")


def lost_frames(seq: np.ndarray) -> int:
    """Frames missing from a run of u16 sequence numbers: wrap-around aware; repeats and frames whose stamps
    sort slightly out of order count zero (each step is taken as the nearest one modulo 2^16)."""
    if len(seq) < 2:
        return 0
    unwrapped = unwrap_sequence(seq)
    return int(unwrapped.max() - unwrapped.min() + 1 - len(np.unique(unwrapped)))


def corrupt(path: str | os.PathLike[str], what: str, exc: BaseException) -> InputError:
    """The one error for an unreadable part of a session, pointing at the tool that saves the rest."""
    return InputError(f"{path}: {what} ({exc}); `hapticli recover {path} -o FIXED.mcap` saves the rest")


def open_session(path: str | os.PathLike[str]) -> tuple[BinaryIO, McapReader]:
    """Open a complete MCAP file for reading; InputError for anything else (caller closes the stream)."""
    p = Path(path)
    try:
        f = open(p, "rb")  # noqa: SIM115 (returned to the caller)
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror}") from None
    try:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise InputError(f"{p}: not an MCAP file")
        f.seek(-len(MAGIC), os.SEEK_END)
        if f.tell() < len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise InputError(
                f"{p}: truncated MCAP file (no footer; was the recorder killed?): "
                f"repair it with `hapticli recover {p} -o FIXED.mcap`"
            )
        f.seek(0)
        reader = make_reader(f, decoder_factories=[_OwnSchemaDecoderFactory(), DecoderFactory()])
        reader.get_summary()  # reads and checks the footer and summary now, not half-way through
    except (*UNREADABLE, OSError) as exc:
        f.close()
        raise corrupt(p, "corrupt MCAP file", exc) from None
    except BaseException:
        f.close()
        raise
    return f, reader


class _OwnSchemaDecoderFactory(McapDecoderFactory):
    """CDR messages of the types our writer uses: the per-frame ones (IMU, joint states) by session/cdr.py's
    fixed-layout readers (light views of the fields the loader reads), the rest through the rosbags
    typestore's generated deserialisers (a quarter of mcap_ros2's dynamic decoder's time). Only for a
    schema whose definition is exactly the one we write; anything else goes on to mcap_ros2's decoder,
    which follows the file's own definitions. A message that is not little-endian CDR goes to rosbags."""

    def decoder_for(self, message_encoding: str, schema_record: Schema | None):
        if message_encoding != "cdr" or schema_record is None or schema_record.encoding != "ros2msg":
            return None
        name = schema_record.name
        if name not in _OUR_TYPES or schema_record.data != schema.msgdef(name).encode():
            return None
        store = get_typestore(schema.STORE)
        fixed = cdr.READERS.get(name)
        if fixed is None:
            return lambda data: store.deserialize_cdr(data, name)
        return lambda data: fixed(data) if data[:4] == cdr.ENCAPSULATION else store.deserialize_cdr(data, name)


_OUR_TYPES = {t.msgtype for t in schema.TOPICS}


def _decoded(reader: McapReader, path: Path, topics: Iterable[Topic]) -> Iterator[tuple[str, Any, int]]:
    """(topic, decoded message, MCAP sequence) in file order (a log-time merge costs a fifth of the
    read time; callers sort by stamp), checking each topic's type."""
    wanted = {t.name: t for t in topics}
    try:
        for sch, channel, message, decoded in reader.iter_decoded_messages(topics=list(wanted), log_time_order=False):
            expected = wanted[channel.topic].msgtype
            if sch is None or sch.name != expected:
                found = sch.name if sch else "no schema"
                raise InputError(f"{path}: topic {channel.topic} has type {found}, expected {expected}")
            yield channel.topic, decoded, message.sequence
    except UNREADABLE as exc:
        raise corrupt(path, "cannot decode messages", exc) from None


def _stamp_of(msg: Any) -> int:
    """A message's stamp in ns: its header's, or rcl_interfaces/Log's own."""
    return stamp_ns(msg.header.stamp if hasattr(msg, "header") else msg.stamp)


def _joints(msgs: list[Any], path: Path) -> JointStates:
    names = tuple(msgs[0].name)
    for m in msgs:
        if tuple(m.name) != names or len(m.position) != len(names) or len(m.velocity) != len(names):
            raise InputError(
                f"{path}: {schema.JOINT_STATES.name}: joint names or sizes change "
                f"within the file ({names} vs {tuple(m.name)})"
            )
    return JointStates(
        t=np.array([stamp_ns(m.header.stamp) for m in msgs], np.int64) / 1e9,
        names=names,
        position=np.array([m.position for m in msgs], float).reshape(len(msgs), len(names)),
        velocity=np.array([m.velocity for m in msgs], float).reshape(len(msgs), len(names)),
    )


def _imu(by_topic: dict[str, list[tuple[Any, int]]]) -> ImuSeries:
    """Join the three IMU topics on their shared stamp; forward-fill the on-change calibration."""

    def keyed(topic: Topic) -> dict[tuple[int, int], Any]:
        return {(stamp_ns(m.header.stamp), s): m for m, s in by_topic[topic.name]}

    imu, lin, grav = keyed(schema.IMU), keyed(schema.LINEAR_ACCELERATION), keyed(schema.GRAVITY)
    keys = sorted(imu.keys() & lin.keys() & grav.keys())  # (stamp, frame sequence number)
    ns = np.array([k[0] for k in keys], np.int64)
    cal_msgs = sorted(
        ((stamp_ns(m.header.stamp), m) for m, _ in by_topic.get(schema.CALIBRATION.name, [])), key=lambda sm: sm[0]
    )
    cal_ns = np.array([c[0] for c in cal_msgs], np.int64)
    cal_val = np.array([[int(kv.value) for kv in m.status[0].values] for _, m in cal_msgs], int)
    cal_val = cal_val.reshape(-1, len(schema.CALIBRATION_KEYS))
    idx = np.searchsorted(cal_ns, ns, side="right") - 1
    calibration = np.where(idx[:, None] >= 0, cal_val[np.maximum(idx, 0)] if len(cal_val) else 0, 0)

    def vec(v: Any) -> list[float]:
        return [v.x, v.y, v.z]

    return ImuSeries(
        t=ns / 1e9,
        orientation=np.array([[q.x, q.y, q.z, q.w] for q in (imu[k].orientation for k in keys)], float).reshape(-1, 4),
        angular_velocity=np.array([vec(imu[k].angular_velocity) for k in keys], float).reshape(-1, 3),
        linear_acceleration=np.array([vec(lin[k].vector) for k in keys], float).reshape(-1, 3),
        gravity=np.array([vec(grav[k].vector) for k in keys], float).reshape(-1, 3),
        calibration=calibration.astype(int).reshape(-1, 4),
        seq=np.array([k[1] for k in keys], np.int64),
    )


def _ground_truth(msgs: list[Any]) -> GroundTruth:
    p0 = np.array([[m.points[0].x, m.points[0].y, m.points[0].z] for m in msgs], float).reshape(-1, 3)
    p1 = np.array([[m.points[1].x, m.points[1].y, m.points[1].z] for m in msgs], float).reshape(-1, 3)
    d = p1 - p0
    make = np.array([stamp_ns(m.header.stamp) for m in msgs], np.int64)
    life = np.array([stamp_ns(m.lifetime) for m in msgs], np.int64)
    return GroundTruth(
        t_make=make / 1e9, t_break=(make + life) / 1e9, point=p0, normal=d / np.linalg.norm(d, axis=1, keepdims=True)
    )


def load_session(path: str | os.PathLike[str], require: Iterable[str] = ("imu", "joints")) -> Session:
    """Read a session into arrays; every part named in `require` (see schema.PARTS) must be present."""
    p = Path(path)
    require = tuple(require)
    unknown = [r for r in require if r not in schema.PARTS]
    if unknown:
        raise ValueError(f"unknown session parts {unknown}; known: {sorted(schema.PARTS)}")
    f, reader = open_session(p)
    with f:
        summary = reader.get_summary()
        channels = summary.channels if summary else {}
        counts_by_id = summary.statistics.channel_message_counts if summary and summary.statistics else {}
        topics = {c.topic: counts_by_id.get(cid, 0) for cid, c in channels.items()}
        for part in require:
            for topic in schema.PARTS[part]:
                if not topics.get(topic.name):
                    present = ", ".join(sorted(t for t, n in topics.items() if n)) or "none"
                    raise InputError(
                        f"{p}: no messages on {topic.name} ({topic.msgtype}), needed for the "
                        f"session's {part}; topics present: {present}"
                    )
        read = [*schema.PARTS["joints"], *schema.PARTS["imu"], schema.CALIBRATION, schema.GROUND_TRUTH, schema.EVENTS]
        by_topic: dict[str, list[tuple[Any, int]]] = {}
        for topic, msg, seq in _decoded(reader, p, read):
            by_topic.setdefault(topic, []).append((msg, seq))
        for msgs in by_topic.values():
            msgs.sort(key=lambda ms: _stamp_of(ms[0]))
        try:
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            reference = _reference(reader)
        except UNREADABLE as exc:
            raise corrupt(p, "cannot read metadata or attachments", exc) from None

    has = {part: all(by_topic.get(t.name) for t in ts) for part, ts in schema.PARTS.items()}
    imu = _imu(by_topic) if has["imu"] else None
    events = [
        Event(stamp_ns(m.stamp) / 1e9, m.name, *decode_message(m.msg)) for m, _ in by_topic.get(schema.EVENTS.name, [])
    ]
    return Session(
        path=p,
        joints=_joints([m for m, _ in by_topic[schema.JOINT_STATES.name]], p) if has["joints"] else None,
        imu=imu,
        ground_truth=_ground_truth([m for m, _ in by_topic[schema.GROUND_TRUTH.name]]) if has["ground_truth"] else None,
        events=events,
        metadata=metadata,
        reference_mesh=reference,
        lost_frames=lost_frames(imu.seq) if imu is not None else 0,
        topics=topics,
    )


def _reference(reader: McapReader) -> bytes | None:
    found = None
    for a in reader.iter_attachments():
        if a.name == schema.REFERENCE_ATTACHMENT:
            found = bytes(a.data)  # the last one wins
    return found


def read_reference_mesh(path: str | os.PathLike[str]) -> bytes | None:
    """The `reference.stl` attachment, if any, without decoding a single message."""
    f, reader = open_session(path)
    with f:
        try:
            return _reference(reader)
        except UNREADABLE as exc:
            raise corrupt(path, "cannot read attachments", exc) from None


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """The metadata records (arm, sensor, plan, sim, tool version), without decoding a single message."""
    f, reader = open_session(path)
    with f:
        try:
            return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except UNREADABLE as exc:
            raise corrupt(path, "cannot read metadata", exc) from None
