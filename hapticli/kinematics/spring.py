"""Geometry of the spring-mounted sensor pad, shared by the simulator and by contact detection.

The coil spring leaves the fingertip frame's origin along its +z (the finger direction) and carries the
pad (the BNO055 board) at its end, `spring_length` away when unbent. The spring bends like a rod of
constant curvature: a bend by angle theta about an axis u perpendicular to the finger (the "bend
rotation" b = theta * u, expressed in the fingertip frame) tilts the pad by exactly that rotation and moves
its centre along a circular arc of the spring's length, so the pad shifts sideways by
L (1 - cos theta) / theta and comes closer to the tip along the finger (L sin theta / theta) as it tilts.
Coil springs do not twist, so any component of b along the finger is dropped.

In the neutral pose the sensor body frame is the fingertip frame rotated by `mount_rpy`; the pad's outward
face (the side that touches things) is `face_axis` in the sensor body frame. When the pad lies flat on a
surface its outward face points into the surface, so the surface normal is minus the face direction.

Every function broadcasts over leading dimensions: rotations (...,3,3), vectors (...,3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hapticli.config.arm import SensorConfig
from hapticli.kinematics.memo import per_object
from hapticli.kinematics.rotations import matrix_rotvec, matvec3, rotvec_matrix_kernel, rpy_matrix

_EPS = 1e-9


@per_object
def mount_rotation(sensor: SensorConfig) -> np.ndarray:
    """The sensor body frame in the fingertip frame in the neutral (unbent) pose, (3,3), read-only; made
    once per SensorConfig object."""
    R = rpy_matrix(np.asarray(sensor.mount_rpy, dtype=float))
    R.setflags(write=False)
    return R


def arc_offset(bend: np.ndarray, length: float | np.ndarray) -> np.ndarray:
    """Pad centre in the fingertip frame for bend rotation(s) `bend` (...,3) and spring (arc) length(s)."""
    b = np.asarray(bend, dtype=float)
    unit = unit_arc_kernel(np.ascontiguousarray(b).reshape(-1, 3)).reshape(b.shape)
    return np.asarray(length, dtype=float)[..., None] * unit


@njit(cache=True)
def unit_arc_kernel(b: np.ndarray) -> np.ndarray:
    """(N,3) bends -> (N,3) pad centres on an arc of unit length (compiled: the simulator asks at 100 Hz)."""
    out = np.empty((b.shape[0], 3))
    for k in range(b.shape[0]):
        bx, by = b[k, 0], b[k, 1]  # no twist about the finger: the z component is dropped
        theta = math.sqrt(bx * bx + by * by)
        # bending about u tips +z towards u x z: b x z = (by, -bx, 0) has length theta, along the arc's side
        if theta < 1e-4:
            side, along = 0.5 - theta * theta / 24.0, 1.0 - theta * theta / 6.0
        else:
            side, along = (1.0 - math.cos(theta)) / (theta * theta), math.sin(theta) / theta
        out[k, 0], out[k, 1], out[k, 2] = side * by, -side * bx, along
    return out


def pad_pose(
    sensor: SensorConfig, R_tip: np.ndarray, p_tip: np.ndarray, bend: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Sensor body orientation (...,3,3) and pad centre (...,3) in the base frame, for the fingertip pose
    (R_tip, p_tip) in the base and a bend rotation in the fingertip frame (None or zeros: unbent)."""
    R_tip = np.asarray(R_tip, dtype=float)
    p_tip = np.asarray(p_tip, dtype=float)
    b = np.zeros(p_tip.shape) if bend is None else np.asarray(bend, dtype=float)
    lead = R_tip.shape[:-2]
    if not lead == p_tip.shape[:-1] == b.shape[:-1]:
        lead = np.broadcast_shapes(lead, p_tip.shape[:-1], b.shape[:-1])
        R_tip, p_tip, b = (np.broadcast_to(a, (*lead, *a.shape[-k:])) for a, k in ((R_tip, 2), (p_tip, 1), (b, 1)))
    R_sensor, p_pad = pad_pose_kernel(
        np.ascontiguousarray(R_tip).reshape(-1, 3, 3),
        np.ascontiguousarray(p_tip).reshape(-1, 3),
        np.ascontiguousarray(b).reshape(-1, 3),
        mount_rotation(sensor),
        float(sensor.spring_length),
    )
    return R_sensor.reshape(*lead, 3, 3), p_pad.reshape(*lead, 3)


@njit(cache=True)
def pad_pose_kernel(
    R_tip: np.ndarray, p_tip: np.ndarray, bend: np.ndarray, mount: np.ndarray, length: float
) -> tuple[np.ndarray, np.ndarray]:
    """R_tip R(b) mount and p_tip + R_tip arc(b) for (N,...) poses, the bend's twist about the finger
    dropped (compiled: the simulator asks at every frame)."""
    b = bend.copy()
    b[:, 2] = 0.0
    Rb = rotvec_matrix_kernel(b)
    arc = unit_arc_kernel(b)
    R_sensor, p_pad = np.empty((len(b), 3, 3)), np.empty((len(b), 3))
    T = np.empty((3, 3))
    for k in range(len(b)):
        R = R_tip[k]
        for i in range(3):
            for j in range(3):
                T[i, j] = R[i, 0] * Rb[k, 0, j] + R[i, 1] * Rb[k, 1, j] + R[i, 2] * Rb[k, 2, j]
        for i in range(3):
            for j in range(3):
                R_sensor[k, i, j] = T[i, 0] * mount[0, j] + T[i, 1] * mount[1, j] + T[i, 2] * mount[2, j]
        p_pad[k] = p_tip[k] + matvec3(R, length * arc[k])
    return R_sensor, p_pad


def face_direction(sensor: SensorConfig, R_sensor: np.ndarray) -> np.ndarray:
    """The pad's outward face direction in the base frame for sensor orientation(s) R_sensor."""
    return np.einsum("...ij,j->...i", np.asarray(R_sensor, dtype=float), sensor.face_axis)


def bend_from_orientation(sensor: SensorConfig, R_tip: np.ndarray, R_sensor: np.ndarray) -> np.ndarray:
    """The bend rotation (fingertip frame, twist about the finger removed) that explains a measured sensor
    orientation R_sensor (base frame) at the fingertip pose R_tip: the inverse of pad_pose's rotation."""
    R_tip, R_sensor = np.broadcast_arrays(np.asarray(R_tip, dtype=float), np.asarray(R_sensor, dtype=float))
    shape = R_tip.shape
    R_bend = _bend_matrix_kernel(
        np.ascontiguousarray(R_tip).reshape(-1, 3, 3),
        np.ascontiguousarray(R_sensor).reshape(-1, 3, 3),
        mount_rotation(sensor),
    )
    b = matrix_rotvec(R_bend)
    b[:, 2] = 0.0
    return b.reshape(shape[:-1])


@njit(cache=True)
def _bend_matrix_kernel(R_tip: np.ndarray, R_sensor: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """R_tip^T R_sensor mount^T for (N,3,3) pairs: the bend rotation as a matrix, in the fingertip frame."""
    out = np.empty((R_tip.shape[0], 3, 3))
    T = np.empty((3, 3))
    for k in range(R_tip.shape[0]):
        A, B = R_tip[k], R_sensor[k]
        for i in range(3):
            for j in range(3):
                T[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]
        for i in range(3):
            for j in range(3):
                out[k, i, j] = T[i, 0] * mount[j, 0] + T[i, 1] * mount[j, 1] + T[i, 2] * mount[j, 2]
    return out


def bend_angle(bend: np.ndarray) -> np.ndarray:
    """Tilt angle (rad) of the pad from its neutral pose for bend rotation(s)."""
    b = np.asarray(bend, dtype=float)
    return np.linalg.norm(b[..., :2], axis=-1)


def contact_estimate(
    sensor: SensorConfig, R_tip: np.ndarray, p_tip: np.ndarray, R_sensor: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What detection can know about a contact: (point (...,3), normal (...,3), bend angle (...)).

    The point is the pad centre on the spring's arc for the bend that the measured orientation implies
    (so the lateral shift of a bent spring is modelled, its compression is not); the normal is minus the
    pad's measured face direction. R_tip/p_tip come from forward kinematics of the measured joints, R_sensor
    is the measured sensor orientation already turned into the base frame."""
    b = bend_from_orientation(sensor, R_tip, R_sensor)
    _, point = pad_pose(sensor, R_tip, p_tip, b)
    normal = -face_direction(sensor, R_sensor)
    normal = normal / np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), _EPS)
    return point, normal, bend_angle(b)
