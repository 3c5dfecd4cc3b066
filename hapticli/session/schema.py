"""The session file's schema: every topic, its ROS 2 type, and the message definitions stored with it.

Only ROS 2 message types, CDR-encoded, so that Foxglove, rosbags, mcap_ros2 and `ros2 bag play` all read
a session (a file that mixes in JSON channels is unreadable by rosbags). The `ros2msg` definitions are
generated from the rosbags typestore (ROS 2 Humble), so no ROS installation is needed.

    topic                           type                                 content
    /joint_states                   sensor_msgs/msg/JointState           joint angles (rad), velocities
    /fingertip/imu                  sensor_msgs/msg/Imu                  BNO055 fusion orientation (in its
                                                                         own earth frame), gyro (rad/s),
                                                                         acceleration = linear + gravity
    /fingertip/linear_acceleration  geometry_msgs/msg/Vector3Stamped     gravity-compensated (m/s^2)
    /fingertip/gravity              geometry_msgs/msg/Vector3Stamped     gravity in the sensor frame
    /fingertip/calibration          diagnostic_msgs/msg/DiagnosticArray  sys/gyro/accel/mag 0..3, on change
    /tf, /tf_static                 tf2_msgs/msg/TFMessage               arm links and fingertip frames
    /ground_truth/contacts          visualization_msgs/msg/Marker        simulated truth: an ARROW from the
                                                                         contact point (points[0]) along the
                                                                         normal (points[1]); stamp = contact
                                                                         made, lifetime = its duration;
                                                                         text RIM_TEXT (and red) where the
                                                                         pad rested on its rim
    /events                         rcl_interfaces/msg/Log               plan/recorder events: name = kind,
                                                                         msg = text (Foxglove's Log panel),
                                                                         then a line of JSON fields
                                                                         (session/events.py)

The three IMU topics of one BNO055 frame share its header stamp, and their MCAP `sequence` field is the
frame's sequence number (u16, wraps), from which lost frames are counted. Every message's log time and
publish time equal its header stamp, so a session replays on its own clock: on a real arm that is
wall-clock (Unix) time, on the lock-step simulator session time from 0 (the same seed gives the same
file), on the real-time simulator a scaled clock started at the wall-clock time of the start.

Each channel carries the QoS its publisher would offer, in rosbag2's `offered_qos_profiles` metadata
(Humble's YAML), so that `ros2 bag play` republishes it the same way: reliable everywhere, /tf_static
transient-local (latched, as tf2's static broadcaster offers it), the rest volatile. Each message type has
one schema record.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, overload

if TYPE_CHECKING:  # every command imports this module; numpy and rosbags load where they are used
    import numpy as np
    from rosbags.typesys.store import Typestore

BASE_FRAME = "base"  # the arm's base frame: tf root, frame of the ground truth
IMU_FRAME = "imu"  # the BNO055's body frame (tf child frame of the fingertip, when the recorder sends it)


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str  # ROS 2 name, e.g. sensor_msgs/msg/Imu


JOINT_STATES = Topic("/joint_states", "sensor_msgs/msg/JointState")
IMU = Topic("/fingertip/imu", "sensor_msgs/msg/Imu")
LINEAR_ACCELERATION = Topic("/fingertip/linear_acceleration", "geometry_msgs/msg/Vector3Stamped")
GRAVITY = Topic("/fingertip/gravity", "geometry_msgs/msg/Vector3Stamped")
CALIBRATION = Topic("/fingertip/calibration", "diagnostic_msgs/msg/DiagnosticArray")
TF = Topic("/tf", "tf2_msgs/msg/TFMessage")
TF_STATIC = Topic("/tf_static", "tf2_msgs/msg/TFMessage")
GROUND_TRUTH = Topic("/ground_truth/contacts", "visualization_msgs/msg/Marker")
RIM_TEXT = "rim"  # a ground-truth marker's text where the pad rested on its rim
EVENTS = Topic("/events", "rcl_interfaces/msg/Log")

TOPICS: tuple[Topic, ...] = (
    JOINT_STATES,
    IMU,
    LINEAR_ACCELERATION,
    GRAVITY,
    CALIBRATION,
    TF,
    TF_STATIC,
    GROUND_TRUTH,
    EVENTS,
)

# What `load_session(require=...)` can ask for, and the topics each part of a Session is read from.
PARTS: dict[str, tuple[Topic, ...]] = {
    "joints": (JOINT_STATES,),
    "imu": (IMU, LINEAR_ACCELERATION, GRAVITY),
    "ground_truth": (GROUND_TRUTH,),
    "events": (EVENTS,),
}

CALIBRATION_KEYS = ("sys", "gyro", "accel", "mag")  # BNO055 calibration byte, 2 bits each, high to low
REFERENCE_ATTACHMENT = "reference.stl"
ARROW_LENGTH = 0.02  # m, the ground-truth normal arrow as drawn; the reader divides it out again


@functools.cache
def typestore() -> Typestore:
    """rosbags' ROS 2 Humble message types, loaded on first use (a command that neither reads nor writes
    a recording, such as `reconstruct` of a PLY, does without rosbags' import)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


@functools.cache
def offered_qos(topic: Topic) -> str:
    """rosbag2's `offered_qos_profiles` channel metadata for a topic: one reliable profile, transient-local
    for /tf_static (a late subscriber still gets the static transforms), volatile for the rest."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2.metadata import dump_qos_v8

    infinite = QosTime(2147483647, 4294967295)  # rmw's "infinite" duration, as rosbag2 records it
    durability = QosDurability.TRANSIENT_LOCAL if topic == TF_STATIC else QosDurability.VOLATILE
    profile = Qos(
        QosHistory.UNKNOWN,
        0,
        QosReliability.RELIABLE,
        durability,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        avoid_ros_namespace_conventions=False,
    )
    return dump_qos_v8([profile])


@functools.cache
def msgdef(msgtype: str) -> str:
    """The concatenated `ros2msg` definition of a type (its own text, then each dependency after a
    line of '=' and 'MSG: pkg/Name'), as rosbag2's MCAP storage writes it."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


def to_ns(t: float) -> int:
    """Session-clock seconds to integer nanoseconds (whole seconds split off first to keep precision)."""
    if not t >= 0.0:
        raise ValueError(f"session times must be non-negative seconds, got {t}")
    whole = int(t)
    return whole * 1_000_000_000 + round((t - whole) * 1e9)


@overload
def to_seconds(ns: int) -> float: ...
@overload
def to_seconds(ns: np.ndarray) -> np.ndarray: ...
def to_seconds(ns: int | np.ndarray) -> float | np.ndarray:
    """Nanoseconds (an int or an int64 array) to seconds, the inverse of `to_ns` for wall-clock times.

    `ns / 1e9` first rounds `ns` to a float (it exceeds 2**53) and then divides, which misses the
    float the recorder wrote by one ulp for about one wall-clock time in fifteen; the whole seconds
    are exact as floats, so splitting them off leaves one rounding."""
    return ns // 1_000_000_000 + (ns % 1_000_000_000) / 1e9


def stamp(ns: int) -> dict[str, int]:
    """A builtin_interfaces/Time (or Duration) from nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def stamp_ns(value: object) -> int:
    """Nanoseconds of a decoded builtin_interfaces/Time or Duration."""
    return int(value.sec) * 1_000_000_000 + int(value.nanosec)  # type: ignore[attr-defined]
