"""A recording's IMU and joint-state messages as arrays: hapticli's BNO055 topics, or any robot's.

hapticli records the BNO055's fusion outputs on three topics (sensor_msgs/Imu with the raw acceleration,
and the chip's own gravity-compensated acceleration and gravity vector as Vector3Stamped beside it). Any
other robot's recording has a standard sensor_msgs/Imu alone, with orientation and an acceleration that
per REP 145 includes gravity (the specific force: +g upwards at rest), though some drivers publish it
already removed. Which one a recording has is told from the data: at rest and on average the
acceleration turned into the orientation's fixed frame is gravity, so its median there is about 9.8 m/s^2
(included) or about 0 (removed). Included gravity is then subtracted along that frame's vertical.

Joint states are matched to the arm's joints by name: other joints (a gripper's, a mobile base's) are
ignored, messages that carry none of the arm's joints (another publisher on the topic) are skipped.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.errors import InputError
from hapticli.session import schema
from hapticli.session.recording import Message, TopicInfo
from hapticli.session.schema import stamp_ns, to_seconds

log = logging.getLogger(__name__)

IMU_TYPE = schema.IMU.msgtype
JOINTS_TYPE = schema.JOINT_STATES.msgtype
STANDARD_GRAVITY = 9.80665  # m/s^2
VERTICAL_TOLERANCE = math.radians(10.0)  # a median gravity this close to the frame's +-z is taken as exact
# median acceleration magnitudes (m/s^2, in the orientation's frame) that tell the two conventions apart
INCLUDED_ABOVE, REMOVED_BELOW = 0.7 * STANDARD_GRAVITY, 0.3 * STANDARD_GRAVITY


def choose_imu_topic(path: Path, topics: dict[str, TopicInfo], wanted: str | None) -> str | None:
    """The IMU topic: `wanted` (checked), else the only sensor_msgs/Imu topic; None if there is none."""
    imu_topics = sorted(t for t, info in topics.items() if info.msgtype == IMU_TYPE)
    if wanted is not None:
        if wanted not in topics:
            raise InputError(
                f"{path}: no topic {wanted} (--imu-topic); {IMU_TYPE} topics: {', '.join(imu_topics) or 'none'}"
            )
        if topics[wanted].msgtype != IMU_TYPE:
            raise InputError(f"{path}: topic {wanted} has type {topics[wanted].msgtype}, expected {IMU_TYPE}")
        return wanted
    if len(imu_topics) > 1:
        raise InputError(
            f"{path}: several sensor_msgs/msg/Imu topics ({', '.join(imu_topics)}): choose one with --imu-topic"
        )
    return imu_topics[0] if imu_topics else None


def bno055_topics(imu_topic: str, topics: dict[str, TopicInfo]) -> dict[str, str] | None:
    """hapticli's BNO055 topics beside `imu_topic` (same namespace), if the recording has them:
    {'linear_acceleration': topic, 'gravity': topic, 'calibration': topic or absent}."""
    ns = imu_topic.rsplit("/", 1)[0]
    found = {}
    for part, own in (("linear_acceleration", schema.LINEAR_ACCELERATION), ("gravity", schema.GRAVITY)):
        name = f"{ns}/{own.name.rsplit('/', 1)[1]}"
        if name not in topics or topics[name].msgtype != own.msgtype or not topics[name].count:
            return None
        found[part] = name
    calibration = f"{ns}/{schema.CALIBRATION.name.rsplit('/', 1)[1]}"
    if topics.get(calibration) and topics[calibration].msgtype == schema.CALIBRATION.msgtype:
        found["calibration"] = calibration
    return found


def in_stamp_order(msgs: Sequence[Message]) -> tuple[list[Message], np.ndarray]:
    """The messages sorted by their header stamps, and the stamps (N,) int ns; the recorder's log times
    where a publisher leaves every stamp zero. (Sorting here, where the stamps are read anyway, instead of
    by a Python key over every message.)"""
    ns = np.array([stamp_ns(m.msg.header.stamp) for m in msgs], np.int64)
    if len(ns) and not ns.any():
        log.info("%s: every header stamp is zero: using the recorder's log times", msgs[0].topic)
        ns = np.array([m.log_time for m in msgs], np.int64)
    if np.all(ns[1:] >= ns[:-1]):
        return list(msgs), ns
    order = np.argsort(ns, kind="stable")
    return [msgs[i] for i in order], ns[order]


def _vec(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def standard_imu(path: Path, msgs: Sequence[Message], gravity: str) -> dict[str, np.ndarray]:
    """Arrays of a standard sensor_msgs/Imu topic in stamp order: t (s), orientation (xyzw),
    angular_velocity, linear_acceleration (gravity removed), gravity (sensor frame)."""
    topic = msgs[0].topic
    msgs, ns = in_stamp_order(msgs)
    q = np.array([(m.msg.orientation.x, m.msg.orientation.y, m.msg.orientation.z, m.msg.orientation.w) for m in msgs])
    no_orientation = [m.msg.orientation_covariance[0] == -1.0 for m in msgs]
    norms = np.linalg.norm(q, axis=1)
    if all(no_orientation) or not np.any(norms > 0.5):
        raise InputError(
            f"{path}: {topic} has no orientation (orientation_covariance[0] = -1 or a zero quaternion): "
            "detection needs the sensor's fused orientation"
        )
    acc = np.array([_vec(m.msg.linear_acceleration) for m in msgs], float).reshape(-1, 3)
    usable = (norms > 0.5) & np.isfinite(q).all(axis=1) & np.isfinite(acc).all(axis=1)
    rot = Rotation.from_quat(np.where(usable[:, None], q, [0.0, 0.0, 0.0, 1.0]))
    up, included = _gravity_in_frame(path, topic, rot[usable].apply(acc[usable]), gravity)
    g_sensor = rot.inv().apply(up)
    return {
        "t": to_seconds(ns),
        "orientation": q,
        "angular_velocity": np.array([_vec(m.msg.angular_velocity) for m in msgs], float).reshape(-1, 3),
        "linear_acceleration": acc - g_sensor if included else acc,
        "gravity": g_sensor,
    }


def _gravity_in_frame(path: Path, topic: str, acc_frame: np.ndarray, mode: str) -> tuple[np.ndarray, bool]:
    """Gravity's specific force (+g upwards) in the orientation's fixed frame, from the accelerations
    turned into that frame, and whether the topic's acceleration includes it (told or forced)."""
    median = np.median(acc_frame, axis=0) if len(acc_frame) else np.zeros(3)
    size = float(np.linalg.norm(median))
    if mode == "auto":
        if size >= INCLUDED_ABOVE:
            mode = "included"
        elif size <= REMOVED_BELOW:
            mode = "removed"
        else:
            raise InputError(
                f"{path}: cannot tell whether {topic}'s acceleration includes gravity (median {size:.2f} m/s^2 "
                "in the orientation's frame): give --gravity included or --gravity removed"
            )
        told = "from the data"
    else:
        told = "as --gravity says"
    direction = median / size if size > 0 else np.array([0.0, 0.0, 1.0])
    vertical = np.array([0.0, 0.0, math.copysign(1.0, direction[2])])
    if math.acos(min(1.0, abs(float(direction[2])))) <= VERTICAL_TOLERANCE or mode == "removed":
        direction = vertical
    up = STANDARD_GRAVITY * direction
    if mode == "included":
        log.info(
            "%s: acceleration includes gravity (REP 145; %s: median %.2f m/s^2 along (%.2f, %.2f, %.2f) of the "
            "orientation's frame); subtracting %.5g m/s^2 along (%.0f, %.0f, %.0f)",
            topic,
            told,
            size,
            *median / max(size, 1e-12),
            STANDARD_GRAVITY,
            *direction,
        )
    else:
        log.info("%s: acceleration already without gravity (%s: median %.2f m/s^2)", topic, told, size)
    return up, mode == "included"


def _matched(
    path: Path, topic: str, msgs: list[Message], layout: tuple[str, ...], names: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (NaN where left out) of `names` from messages that share one list of
    names, `layout`; a joint of `names` missing from it is an error naming it."""
    index = {n: i for i, n in enumerate(layout)}
    missing = [n for n in names if n not in index]
    if missing:
        at = to_seconds(stamp_ns(msgs[0].msg.header.stamp))
        raise InputError(
            f"{path}: {topic} has no joint {missing[0]!r} (of the arm's {', '.join(names)}); "
            f"its message at {at:.3f} s names {', '.join(layout)}"
        )
    pos = [m.msg.position for m in msgs]
    vel = [m.msg.velocity for m in msgs]
    if any(len(p) != len(layout) for p in pos) or any(len(v) not in (0, len(layout)) for v in vel):
        raise InputError(f"{path}: {topic}: a message's positions or velocities do not match its {len(layout)} names")
    idx = [index[n] for n in names]
    velocity = np.full((len(msgs), len(names)), np.nan)
    given = [k for k, v in enumerate(vel) if len(v)]
    if given:
        rows = vel if len(given) == len(msgs) else [vel[k] for k in given]
        velocity[given] = np.array(rows, float).reshape(len(given), len(layout))[:, idx]
    return np.array(pos, float).reshape(len(msgs), len(layout))[:, idx], velocity


def joint_arrays(
    path: Path, msgs: Sequence[Message], names: tuple[str, ...] | None
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """(names, t (N,) s, position (N,J), velocity (N,J)) of a sensor_msgs/JointState topic in stamp order.
    With `names`, those joints by name (others ignored, messages with none of them skipped); without,
    the names every message must share. Velocities a publisher leaves out are differentiated. Messages
    are grouped by their list of names (one or a few per recording), so the matching is done per group."""
    topic = msgs[0].topic if msgs else schema.JOINT_STATES.name
    msgs, ns = in_stamp_order(msgs)
    layouts: dict[tuple[str, ...], list[int]] = {}
    for k, m in enumerate(msgs):
        layouts.setdefault(tuple(m.msg.name), []).append(k)
    if names is None:
        if len(layouts) > 1:
            first, other = list(layouts)[:2]
            raise InputError(
                f"{path}: {topic}: joint names change within the recording ({first} vs {other}); "
                "give --arm to pick the arm's joints by name"
            )
        names = next(iter(layouts), ())
    position = np.full((len(msgs), len(names)), np.nan)
    velocity = np.full((len(msgs), len(names)), np.nan)
    kept = np.zeros(len(msgs), dtype=bool)
    for layout, ks in layouts.items():
        if any(n in layout for n in names):  # else another publisher's joints
            position[ks], velocity[ks] = _matched(path, topic, [msgs[k] for k in ks], layout, names)
            kept[ks] = True
    if not kept.any():
        found = sorted({n for layout in layouts for n in layout})
        raise InputError(
            f"{path}: {topic} has no joint {names[0]!r} (nor any of the arm's {', '.join(names)}); "
            f"it names {', '.join(found) or 'no joints'}"
        )
    t = to_seconds(ns[kept])
    position, velocity = position[kept], velocity[kept]
    if np.isnan(velocity).any():
        if len(t) < 2:
            raise InputError(f"{path}: {topic}: one joint state without velocities: nothing to differentiate")
        log.info("%s: velocities missing: differentiated from the positions", topic)
        velocity = np.where(np.isnan(velocity), np.gradient(position, t, axis=0), velocity)
    return names, t, position, velocity
