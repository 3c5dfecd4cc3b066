"""load_session: THE way the rest of hapticli reads a recording, into numpy arrays per part.

Any recording session/recording.py opens: hapticli's own MCAP sessions (BNO055 topics, metadata with the
arm, ground truth), the same converted by `rosbags-convert` to a ROS 1 bag or a rosbag2 sqlite3 bag, and
other robots' recordings with a standard sensor_msgs/Imu and sensor_msgs/JointState (session/imu.py says
how those are read). Every CRC an MCAP file stores is checked first.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.arm import ArmConfig, arm_from_text
from hapticli.errors import InputError
from hapticli.hardware.sequence import count_sequence
from hapticli.session import imu as imu_topics
from hapticli.session import schema
from hapticli.session.choice import GRAVITY_MODES, TopicChoice
from hapticli.session.columns import Columns, columns_of
from hapticli.session.events import Event, decode_message
from hapticli.session.recording import Message, Recording, open_recording
from hapticli.session.schema import stamp_ns, to_seconds


@dataclass
class JointStates:
    t: np.ndarray  # (N,) s
    names: tuple[str, ...]
    position: np.ndarray  # (N, J) rad
    velocity: np.ndarray  # (N, J) rad/s

    def select(self, names: Iterable[str], where: str) -> JointStates:
        """These joints, in this order (an arm's joints out of a robot's larger joint states)."""
        names = tuple(names)
        missing = [n for n in names if n not in self.names]
        if missing:
            raise InputError(
                f"{where}: the joint states have no joint {missing[0]!r} (of the arm's {', '.join(names)}); "
                f"they name {', '.join(self.names) or 'no joints'}"
            )
        if names == self.names:
            return self
        idx = [self.names.index(n) for n in names]
        return JointStates(self.t, names, self.position[:, idx], self.velocity[:, idx])


@dataclass
class ImuSeries:
    t: np.ndarray  # (N,) s
    orientation: np.ndarray  # (N, 4) xyzw, in the sensor's own earth frame
    angular_velocity: np.ndarray  # (N, 3) rad/s
    linear_acceleration: np.ndarray  # (N, 3) m/s^2, gravity-compensated
    gravity: np.ndarray  # (N, 3) m/s^2
    calibration: np.ndarray  # (N, 4) int: sys, gyro, accel, mag (0..3; -1: not recorded)
    seq: np.ndarray | None  # (N,) int: the BNO055 frames' u16 sequence numbers (hapticli's MCAP files only)


@dataclass
class GroundTruth:
    t_make: np.ndarray  # (M,) s
    t_break: np.ndarray  # (M,) s
    point: np.ndarray  # (M, 3) m, base frame
    normal: np.ndarray  # (M, 3) unit, base frame
    on_rim: np.ndarray  # (M,) bool: the pad rested on its rim (tilt at the spring's limit, or held by an edge)


@dataclass
class Session:
    path: Path
    joints: JointStates | None  # None only when not required and absent; likewise imu
    imu: ImuSeries | None
    ground_truth: GroundTruth | None
    events: list[Event]  # in time order
    metadata: dict[str, dict[str, str]]
    reference_mesh: bytes | None
    lost_frames: int | None  # None: the recording has no frame sequence numbers
    topics: dict[str, int] = field(default_factory=dict)  # message count of every topic in the file

    def arm(self) -> ArmConfig:
        """The arm the session was recorded with (its file's text is in the metadata)."""
        arm = metadata_arm(self.metadata, self.path)
        if arm is None:
            raise InputError(
                f"{self.path}: the recording does not say which arm it is (no hapticli metadata): "
                "give --arm planar4|arm6|ARM.toml"
            )
        return arm


def metadata_arm(metadata: dict[str, dict[str, str]], path: str | os.PathLike[str]) -> ArmConfig | None:
    """The arm in a session's metadata (its file's text, and its URDF's if it has one), or None."""
    record = metadata.get("arm", {})
    if "toml" not in record:
        return None
    return arm_from_text(record["toml"], f"{path}: arm metadata", urdf_text=record.get("urdf"))


def lost_frames(seq: np.ndarray) -> int:
    """Frames missing from a run of u16 sequence numbers in time order (hapticli.hardware.sequence's rule:
    wrap-around aware; repeats, reordered frames and device resets lose nothing)."""
    return count_sequence(seq).lost


_KEY = np.dtype([("stamp", "<i8"), ("sequence", "<i8")])


def _last_by_key(c: Columns) -> tuple[np.ndarray, np.ndarray]:
    """A topic's distinct (stamp, sequence) keys, sorted, and the index of each key's last message."""
    keys = np.empty(len(c.stamp_ns), _KEY)
    keys["stamp"], keys["sequence"] = c.stamp_ns, c.sequence
    unique, first_from_end = np.unique(keys[::-1], return_index=True)
    return unique, len(keys) - 1 - first_from_end


def _joined(*topics: Columns) -> tuple[np.ndarray, list[np.ndarray]]:
    """The (stamp, sequence) keys every topic has, sorted, and per topic the index of its message of each
    key (the last one where a key repeats)."""
    keys, index = _last_by_key(topics[0])
    indices = [index]
    for c in topics[1:]:
        other, other_index = _last_by_key(c)
        keys, mine, theirs = np.intersect1d(keys, other, assume_unique=True, return_indices=True)
        indices = [ix[mine] for ix in indices] + [other_index[theirs]]
    return keys, indices


def _bno055_imu(
    columns: dict[str, Columns], by_topic: dict[str, list[Message]], imu: str, extra: dict[str, str], own: bool
) -> ImuSeries:
    """hapticli's three IMU topics joined on their shared stamp (and, in its own files, the frame sequence
    number); the on-change calibration filled forward."""

    def of(topic: str, msgtype: str) -> Columns:
        return columns[topic] if topic in columns else columns_of(by_topic.get(topic, []), msgtype)

    imu_c = of(imu, schema.IMU.msgtype)
    lin = of(extra["linear_acceleration"], schema.LINEAR_ACCELERATION.msgtype)
    grav = of(extra["gravity"], schema.GRAVITY.msgtype)
    keys, (i, j, k) = _joined(imu_c, lin, grav)
    ns = keys["stamp"]
    cal_msgs = sorted(
        ((stamp_ns(m.msg.header.stamp), m.msg) for m in by_topic.get(extra.get("calibration", ""), [])),
        key=lambda sm: sm[0],
    )
    cal_ns = np.array([c[0] for c in cal_msgs], np.int64)
    cal_val = np.array([[int(kv.value) for kv in m.status[0].values] for _, m in cal_msgs], int)
    cal_val = cal_val.reshape(-1, len(schema.CALIBRATION_KEYS))
    idx = np.searchsorted(cal_ns, ns, side="right") - 1
    calibration = np.where(idx[:, None] >= 0, cal_val[np.maximum(idx, 0)] if len(cal_val) else -1, -1)
    return ImuSeries(
        t=to_seconds(ns),
        orientation=imu_c.values["orientation"][i],
        angular_velocity=imu_c.values["angular_velocity"][i],
        linear_acceleration=lin.values["vector"][j],
        gravity=grav.values["vector"][k],
        calibration=calibration.astype(int).reshape(-1, 4),
        seq=keys["sequence"].copy() if own else None,
    )


def _joint_states(path: Path, topic: str, c: Columns) -> JointStates:
    """A joint-state topic of one layout, in stamp order (the recorder's log times where every stamp is
    zero), as imu_topics.joint_arrays reads it message by message."""
    if not c.names:
        raise InputError(f"{path}: {topic}: the joint states name no joints")
    ns = c.stamp_ns if c.stamp_ns.any() else c.log_time
    order = np.argsort(ns, kind="stable")
    return JointStates(to_seconds(ns[order]), c.names, c.values["position"][order], c.values["velocity"][order])


def _ground_truth(msgs: list[Any]) -> GroundTruth:
    p0 = np.array([[m.points[0].x, m.points[0].y, m.points[0].z] for m in msgs], float).reshape(-1, 3)
    p1 = np.array([[m.points[1].x, m.points[1].y, m.points[1].z] for m in msgs], float).reshape(-1, 3)
    d = p1 - p0
    make = np.array([stamp_ns(m.header.stamp) for m in msgs], np.int64)
    life = np.array([stamp_ns(m.lifetime) for m in msgs], np.int64)
    return GroundTruth(
        t_make=to_seconds(make),
        t_break=to_seconds(make + life),
        point=p0,
        normal=d / np.linalg.norm(d, axis=1, keepdims=True),
        on_rim=np.array([m.text == schema.RIM_TEXT for m in msgs], bool),
    )


def _check_parts(rec: Recording, require: tuple[str, ...], imu: str | None, joints: str) -> None:
    """Every part in `require` has messages on its topics, and every topic read has the type expected
    (InputError naming what is missing or wrong)."""
    present = ", ".join(sorted(t for t, i in rec.topics.items() if i.count)) or "none"
    if "imu" in require and imu is None:
        raise InputError(
            f"{rec.path}: no messages on a {schema.IMU.msgtype} topic (hapticli's: {schema.IMU.name}), "
            f"needed for the session's imu; topics present: {present}"
        )
    named = {
        "imu": [(imu, schema.IMU.msgtype)],
        "joints": [(joints, schema.JOINT_STATES.msgtype)],
        **{
            part: [(t.name, t.msgtype) for t in ts]
            for part, ts in schema.PARTS.items()
            if part not in ("imu", "joints")
        },
    }
    for part, topics in named.items():
        for name, msgtype in topics:
            info = rec.topics.get(name)
            if info is not None and info.msgtype != msgtype:
                raise InputError(f"{rec.path}: topic {name} has type {info.msgtype}, expected {msgtype}")
            if part in require and (info is None or not info.count):
                raise InputError(
                    f"{rec.path}: no messages on {name} ({msgtype}), needed for the session's {part}; "
                    f"topics present: {present}"
                )


def _reference(rec: Recording) -> bytes | None:
    """The `reference.stl` attachment, if any (the last one wins)."""
    return next((data for name, _, data in reversed(rec.attachments()) if name == schema.REFERENCE_ATTACHMENT), None)


def _read(
    rec: Recording, imu: str | None, extra: dict[str, str] | None, choice: TopicChoice
) -> tuple[dict[str, list[Message]], dict[str, Columns]]:
    """The messages load_session reads, by topic; the per-sample ones as Columns where they can be."""
    read = [
        choice.joints,
        *([imu] if imu else []),
        *(extra or {}).values(),
        schema.GROUND_TRUTH.name,
        schema.EVENTS.name,
    ]
    present = [t for t in read if t in rec.topics]
    columnar = [imu, extra["linear_acceleration"], extra["gravity"]] if imu and extra else []
    if choice.joint_names is None:  # else joint_arrays picks the arm's joints out of any layout
        columnar.append(choice.joints)
    messages, columns = rec.messages_and_columns(present, [t for t in columnar if t in present])
    by_topic: dict[str, list[Message]] = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m)
    return by_topic, columns


def load_session(
    path: str | os.PathLike[str], require: Iterable[str] = ("imu", "joints"), choice: TopicChoice | None = None
) -> Session:
    """Read a recording into arrays; every part named in `require` (see schema.PARTS) must be present.
    `choice` names the IMU and joint-state topics of a foreign recording (default: hapticli's)."""
    p = Path(path)
    require = tuple(require)
    choice = choice or TopicChoice()
    unknown = [r for r in require if r not in schema.PARTS]
    if unknown:
        raise ValueError(f"unknown session parts {unknown}; known: {sorted(schema.PARTS)}")
    if choice.gravity not in GRAVITY_MODES:
        raise ValueError(f"gravity must be one of {GRAVITY_MODES}, not {choice.gravity!r}")
    with open_recording(p) as rec:
        imu = imu_topics.choose_imu_topic(p, rec.topics, choice.imu)
        _check_parts(rec, require, imu, choice.joints)
        extra = imu_topics.bno055_topics(imu, rec.topics) if imu else None
        by_topic, columns = _read(rec, imu, extra, choice)
        metadata = rec.metadata()
        reference = _reference(rec)
        topics = {t: info.count for t, info in rec.topics.items()}
        own = rec.own

    imu_series = None
    if imu and (by_topic.get(imu) or imu in columns):
        if extra:
            imu_series = _bno055_imu(columns, by_topic, imu, extra, own)
        else:
            a = imu_topics.standard_imu(p, by_topic[imu], choice.gravity)
            imu_series = ImuSeries(**a, calibration=np.full((len(a["t"]), 4), -1), seq=None)
    joints = None
    if choice.joints in columns:
        joints = _joint_states(p, choice.joints, columns[choice.joints])
    elif by_topic.get(choice.joints):
        names, t, position, velocity = imu_topics.joint_arrays(p, by_topic[choice.joints], choice.joint_names)
        joints = JointStates(t, names, position, velocity)
    truth = sorted(by_topic.get(schema.GROUND_TRUTH.name, []), key=lambda m: stamp_ns(m.msg.header.stamp))
    events = [
        Event(to_seconds(stamp_ns(m.msg.stamp)), m.msg.name, *decode_message(m.msg.msg))
        for m in sorted(by_topic.get(schema.EVENTS.name, []), key=lambda m: stamp_ns(m.msg.stamp))
    ]
    return Session(
        path=p,
        joints=joints,
        imu=imu_series,
        ground_truth=_ground_truth([m.msg for m in truth]) if truth else None,
        events=events,
        metadata=metadata,
        reference_mesh=reference,
        lost_frames=lost_frames(imu_series.seq) if imu_series is not None and imu_series.seq is not None else None,
        topics=topics,
    )


def read_reference_mesh(path: str | os.PathLike[str]) -> bytes | None:
    """The `reference.stl` attachment, if any (the last one wins), without decoding a single message."""
    with open_recording(path) as rec:
        return _reference(rec)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str]]:
    """The metadata records (arm, sensor, plan, sim, tool version), without decoding a single message."""
    with open_recording(path) as rec:
        return rec.metadata()
