"""Results for viewers: a session's contacts, reconstructed mesh and detector channels as a ROS 2 MCAP
file that Foxglove (with hapticli/layouts/session_results.json) shows beside the session itself.

    topic                                    type                                content
    /hapticli/contacts                       visualization_msgs/msg/MarkerArray  one ARROW per contact along
                                                                                 its normal, published at the
                                                                                 contact's time, kept
    /hapticli/contact_cloud                  sensor_msgs/msg/PointCloud2         every contact: x y z normal_x
                                                                                 normal_y normal_z confidence
    /hapticli/mesh                           visualization_msgs/msg/Marker       the mesh, TRIANGLE_LIST
    /hapticli/detector/contact_acceleration  std_msgs/msg/Float64                m/s^2, at each IMU sample
    /hapticli/detector/tilt                  std_msgs/msg/Float64                deg, at each IMU sample
    /hapticli/detector/accel_make, tilt_make std_msgs/msg/Float64                the thresholds (start, end)

Everything is in the session's base frame (its /tf root) and on its clock; the static results are
published at the session's first instant, so they are shown from the start of playback.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import trimesh

from hapticli.io.contacts import Contacts
from hapticli.session import cdr
from hapticli.session.ros2_mcap import Ros2Mcap
from hapticli.session.schema import BASE_FRAME, Topic, stamp, to_ns

CONTACTS = Topic("/hapticli/contacts", "visualization_msgs/msg/MarkerArray")
CONTACT_CLOUD = Topic("/hapticli/contact_cloud", "sensor_msgs/msg/PointCloud2")
MESH = Topic("/hapticli/mesh", "visualization_msgs/msg/Marker")
CONTACT_ACCELERATION = Topic("/hapticli/detector/contact_acceleration", "std_msgs/msg/Float64")
TILT = Topic("/hapticli/detector/tilt", "std_msgs/msg/Float64")
ACCEL_MAKE = Topic("/hapticli/detector/accel_make", "std_msgs/msg/Float64")
TILT_MAKE = Topic("/hapticli/detector/tilt_make", "std_msgs/msg/Float64")
TOPICS = (CONTACTS, CONTACT_CLOUD, MESH, CONTACT_ACCELERATION, TILT, ACCEL_MAKE, TILT_MAKE)

ARROW_LENGTH = 0.02  # m, as the session's ground-truth arrows
_CLOUD_FIELDS = ("x", "y", "z", "normal_x", "normal_y", "normal_z", "confidence")  # PCL's PointNormal names
_FLOAT32 = 7  # sensor_msgs/PointField datatype


@dataclass(frozen=True)
class DetectorTrace:
    """The detector's two channels at each IMU sample and their make thresholds (from a Detection)."""

    t: np.ndarray  # (N,) s
    contact_acceleration: np.ndarray  # (N,) m/s^2
    tilt: np.ndarray  # (N,) rad
    accel_make: float  # m/s^2
    tilt_make: float  # rad


def _marker(ns_time: int, namespace: str, marker_id: int, kind: int, points: np.ndarray, colour, scale) -> dict:
    return {
        "header": {"stamp": stamp(ns_time), "frame_id": BASE_FRAME},
        "ns": namespace,
        "id": marker_id,
        "type": kind,
        "action": 0,  # ADD
        "pose": {"orientation": {"w": 1.0}},
        "scale": dict(zip("xyz", map(float, scale), strict=True)),
        "color": dict(zip("rgba", map(float, colour), strict=True)),
        "points": [{"x": float(x), "y": float(y), "z": float(z)} for x, y, z in points],
    }


def contact_arrow(ns_time: int, i: int, point: np.ndarray, normal: np.ndarray) -> dict:
    """visualization_msgs/Marker ARROW from the contact along its outward normal."""
    ends = np.stack([point, point + ARROW_LENGTH * normal])
    return _marker(ns_time, "contacts", i, 0, ends, (0.95, 0.45, 0.1, 1.0), (0.001, 0.002, 0.004))


def mesh_marker(ns_time: int, mesh: trimesh.Trimesh) -> dict:
    """visualization_msgs/Marker TRIANGLE_LIST: three points per face, in the base frame (metres)."""
    return _marker(ns_time, "mesh", 0, 11, mesh.vertices[mesh.faces].reshape(-1, 3), (0.55, 0.65, 0.9, 0.6), (1, 1, 1))


def contact_cloud(ns_time: int, contacts: Contacts) -> dict:
    """sensor_msgs/PointCloud2 of the contacts with their normals and confidence (float32 fields)."""
    n = len(contacts)
    confidence = contacts.confidence if contacts.confidence is not None else np.ones(n)
    rows = np.column_stack([contacts.points, contacts.normals, confidence]).astype("<f4")
    step = 4 * len(_CLOUD_FIELDS)
    return {
        "header": {"stamp": stamp(ns_time), "frame_id": BASE_FRAME},
        "height": 1,
        "width": n,
        "fields": [{"name": f, "offset": 4 * k, "datatype": _FLOAT32, "count": 1} for k, f in enumerate(_CLOUD_FIELDS)],
        "is_bigendian": False,
        "point_step": step,
        "row_step": step * n,
        "data": rows.tobytes(),
        "is_dense": True,
    }


def _ns(t: float) -> int:
    return to_ns(max(0.0, float(t)))


def write_results(
    path: str | os.PathLike[str],
    start: float,
    contacts: Contacts,
    mesh: trimesh.Trimesh | None,
    trace: DetectorTrace | None,
) -> None:
    """Write the results file (`start`: the session's first instant, s; the caller writes atomically)."""
    t0 = _ns(start)
    with open(path, "wb") as f:
        out = Ros2Mcap(f, 1024 * 1024, [t.msgtype for t in TOPICS])
        times = contacts.t if contacts.t is not None else np.full(len(contacts), start)
        for i, (t, p, n) in enumerate(zip(times, contacts.points, contacts.normals, strict=True)):
            at = _ns(t)
            out.write(CONTACTS, {"markers": [contact_arrow(at, i, p, n)]}, at)
        out.write(CONTACT_CLOUD, contact_cloud(t0, contacts), t0)
        if mesh is not None:
            out.write(MESH, mesh_marker(t0, mesh), t0)
        if trace is not None:
            for t, a, tilt in zip(trace.t, trace.contact_acceleration, trace.tilt, strict=True):
                at = _ns(t)
                out.write(CONTACT_ACCELERATION, cdr.float64(a), at)
                out.write(TILT, cdr.float64(math.degrees(tilt)), at)
            for t in (trace.t[0], trace.t[-1]):
                out.write(ACCEL_MAKE, cdr.float64(trace.accel_make), _ns(t))
                out.write(TILT_MAKE, cdr.float64(math.degrees(trace.tilt_make)), _ns(t))
        out.mcap.finish()
