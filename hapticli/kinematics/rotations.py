"""Small rotation helpers in plain numpy, for the per-sample paths (simulator at 100 Hz, FK in IK loops)
where scipy's Rotation objects cost ten times more than the arithmetic. Results agree with scipy's."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

IDENTITY = np.eye(3)  # read-only: the per-sample paths add to it instead of building one per call
IDENTITY.setflags(write=False)


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll (x), pitch (y), yaw (z): Rz(yaw) Ry(pitch) Rx(roll), (3,3)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products over the last axis, broadcasting (np.cross's axis handling costs more than the
    arithmetic of one or a few vectors; the same products and differences, so the same result)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (...,3,3) of vectors (...,3)."""
    v = np.asarray(v, dtype=float)
    K = np.zeros((*v.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def rotvec_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (...,3,3) from rotation vectors (...,3) (Rodrigues, series near zero)."""
    v = np.asarray(rotvec, dtype=float)
    theta2 = np.add.reduce(v * v, axis=-1)
    theta = np.sqrt(theta2)  # np.linalg.norm's arithmetic without its checks (this runs at 100 Hz)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(theta) / safe)  # sin(t)/t
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(theta)) / (safe * safe))  # (1-cos t)/t^2
    K = skew(v)
    return IDENTITY + a[..., None, None] * K + b[..., None, None] * (K @ K)


def matrix_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (...,3) of rotation matrices (...,3,3); angles near pi go through scipy."""
    R = np.asarray(R, dtype=float)
    vee = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    theta = np.arccos(np.minimum(np.maximum((trace - 1.0) / 2.0, -1.0), 1.0))  # np.clip costs more here
    s = np.sin(theta)
    small = theta < 1e-6
    out = vee * np.where(small, 1.0 + theta**2 / 6.0, theta / np.where(small, 1.0, s))[..., None]
    near_pi = theta > 3.0
    if near_pi.any():
        out[near_pi] = Rotation.from_matrix(R[near_pi]).as_rotvec()
    return out


def matrix_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of one rotation matrix, with w >= 0 (Shepperd's method)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    k = int(np.argmax([tr, m[0, 0], m[1, 1], m[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4])
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = np.array([(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q
