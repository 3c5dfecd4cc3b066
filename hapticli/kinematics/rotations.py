"""Small rotation helpers for the per-sample paths (simulator at 100 Hz, FK in IK loops), where scipy's
Rotation objects cost ten times more than the arithmetic. Results agree with scipy's.

The conversions between rotation vectors and matrices run as compiled loops (numba, `_kernel`
functions): a single 3-vector costs numpy a dozen calls of a microsecond each, the loop one call; the
wrappers keep numpy's broadcasting over leading dimensions, so a batch and one sample share the code."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation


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


@njit(cache=True)
def dot3(a: np.ndarray, b: np.ndarray) -> float:
    """a . b of two 3-vectors, inside compiled kernels."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors, inside compiled kernels."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def matvec3(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v of a 3x3 matrix and a 3-vector, inside compiled kernels."""
    return np.array([dot3(R[0], v), dot3(R[1], v), dot3(R[2], v)])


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
    return rotvec_matrix_kernel(np.ascontiguousarray(v).reshape(-1, 3)).reshape(*v.shape[:-1], 3, 3)


@njit(cache=True)
def rotvec_matrix_kernel(v: np.ndarray) -> np.ndarray:
    """(N,3) -> (N,3,3): R = I + a K + b K^2 with K = [v]x, a = sin(t)/t, b = (1 - cos t)/t^2."""
    out = np.empty((v.shape[0], 3, 3))
    for k in range(v.shape[0]):
        x, y, z = v[k, 0], v[k, 1], v[k, 2]
        theta2 = x * x + y * y + z * z
        theta = math.sqrt(theta2)
        if theta < 1e-6:
            a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
        else:
            a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
        out[k, 0, 0], out[k, 0, 1], out[k, 0, 2] = 1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y
        out[k, 1, 0], out[k, 1, 1], out[k, 1, 2] = b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x
        out[k, 2, 0], out[k, 2, 1], out[k, 2, 2] = b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)
    return out


def matrix_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (...,3) of rotation matrices (...,3,3); angles near pi go through scipy."""
    R = np.asarray(R, dtype=float)
    flat = np.ascontiguousarray(R).reshape(-1, 3, 3)
    out, near_pi = _matrix_rotvec_kernel(flat)
    if near_pi.any():  # the antisymmetric part vanishes at pi: the axis must come from the symmetric part
        out[near_pi] = Rotation.from_matrix(flat[near_pi]).as_rotvec()
    return out.reshape(*R.shape[:-2], 3)


@njit(cache=True)
def _matrix_rotvec_kernel(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,3,3) -> (N,3) rotation vectors from the antisymmetric part, and (N,) the angles above 3 rad,
    where that part is too small to trust."""
    out = np.empty((R.shape[0], 3))
    near_pi = np.zeros(R.shape[0], dtype=np.bool_)
    for k in range(R.shape[0]):
        theta = math.acos(min(max((R[k, 0, 0] + R[k, 1, 1] + R[k, 2, 2] - 1.0) / 2.0, -1.0), 1.0))
        scale = 1.0 + theta * theta / 6.0 if theta < 1e-6 else theta / math.sin(theta)
        out[k, 0] = 0.5 * (R[k, 2, 1] - R[k, 1, 2]) * scale
        out[k, 1] = 0.5 * (R[k, 0, 2] - R[k, 2, 0]) * scale
        out[k, 2] = 0.5 * (R[k, 1, 0] - R[k, 0, 1]) * scale
        near_pi[k] = theta > 3.0
    return out, near_pi


def quat_xyzw_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (...,3,3) of quaternions (...,4, x y z w), normalised first (as scipy's from_quat)."""
    q = np.asarray(q, dtype=float)
    return _quat_matrix_kernel(np.ascontiguousarray(q).reshape(-1, 4)).reshape(*q.shape[:-1], 3, 3)


@njit(cache=True)
def _quat_matrix_kernel(q: np.ndarray) -> np.ndarray:
    out = np.empty((q.shape[0], 3, 3))
    for k in range(q.shape[0]):
        n = math.sqrt(q[k, 0] ** 2 + q[k, 1] ** 2 + q[k, 2] ** 2 + q[k, 3] ** 2)
        x, y, z, w = q[k, 0] / n, q[k, 1] / n, q[k, 2] / n, q[k, 3] / n
        r = out[k]
        r[0, 0], r[0, 1], r[0, 2] = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)
        r[1, 0], r[1, 1], r[1, 2] = 2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)
        r[2, 0], r[2, 1], r[2, 2] = 2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)
    return out


def matrix_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (...,4, x y z w) of rotation matrices (...,3,3), with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    return _matrix_quat_kernel(np.ascontiguousarray(R).reshape(-1, 3, 3)).reshape(*R.shape[:-2], 4)


@njit(cache=True)
def _matrix_quat_kernel(R: np.ndarray) -> np.ndarray:
    """Shepperd: from the largest of the trace and the diagonal, so the divisor is never small."""
    out = np.empty((R.shape[0], 4))
    for k in range(R.shape[0]):
        m = R[k]
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr >= m[0, 0] and tr >= m[1, 1] and tr >= m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + tr)
            x, y, z, w = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4
        elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
            s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            x, y, z, w = s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
        elif m[1, 1] >= m[2, 2]:
            s = 2.0 * math.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
            x, y, z, w = (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
        else:
            s = 2.0 * math.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
            x, y, z, w = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s
        n = math.sqrt(x * x + y * y + z * z + w * w) * (-1.0 if w < 0 else 1.0)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = x / n, y / n, z / n, w / n
    return out
