"""Local quadrics of a curved surface from contacts with normals (MPU's local fits, Ohtake et al. 2003).

Where a planar face meets a curved surface (a cylinder's cap and side), the crease is the intersection of
the plane with the curved surface continued up to it. A smooth field rounds it; a quadric fitted to the
curved side's contacts alone continues that side as it is (a cylinder exactly: x^2 + y^2 = R^2 is one).
The quadric of contact p with normal n is q(x) = n . d + d^T H d / 2 with d = x - p: zero at p with
gradient n there, H from its neighbours' positions (q = 0) and normals (grad q = their normal).
"""

from __future__ import annotations

import numpy as np

SAME_SURFACE = 0.5  # a neighbour whose normal is further than this cosine from the contact's is another surface
RIDGE = 1e-6  # relative damping: what the neighbours leave open is 0 (none: the tangent plane)


def _design(d: np.ndarray) -> np.ndarray:
    """Rows (k, l, 4, 6) mapping H's entries (xx, yy, zz, xy, xz, yz) to H d (3 rows) and d^T H d / 2 / |d|
    (one row, divided by |d| to weigh a position as much as a normal component) for offsets d (k, l, 3)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    o = np.zeros_like(x)
    r = np.linalg.norm(d, axis=-1)
    r = np.where(r > 0, r, 1.0)
    rows = [
        [x, o, o, y, z, o],
        [o, y, o, x, o, z],
        [o, o, z, o, x, y],
        [0.5 * x * x / r, 0.5 * y * y / r, 0.5 * z * z / r, x * y / r, x * z / r, y * z / r],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def fit_hessians(points: np.ndarray, normals: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Per contact its quadric's H (k, 3, 3) from the contacts `neighbours` (k, l) indexes (-1: none) into
    points/normals (n, 3), the contact itself first; neighbours on another surface (normals apart) count not."""
    own, nb = neighbours[:, 0], neighbours[:, 1:]
    d = points[np.maximum(nb, 0)] - points[own, None]
    use = (nb >= 0) & (np.einsum("klj,kj->kl", normals[np.maximum(nb, 0)], normals[own]) > SAME_SURFACE)
    a = _design(d) * use[..., None, None]
    r = np.linalg.norm(d, axis=-1)
    b = np.concatenate(
        [normals[np.maximum(nb, 0)] - normals[own, None], -np.einsum("klj,kj->kl", d, normals[own])[..., None]], axis=-1
    )
    b[..., 3] /= np.where(r > 0, r, 1.0)
    a = a.reshape(len(own), -1, 6)
    b = (b * use[..., None]).reshape(len(own), -1)
    ata = np.einsum("kri,krj->kij", a, a)
    ata += (RIDGE * np.trace(ata, axis1=1, axis2=2)[:, None, None] + 1e-12) * np.eye(6)
    h = np.linalg.solve(ata, np.einsum("kri,kr->ki", a, b)[..., None])[..., 0]
    xx, yy, zz, xy, xz, yz = h.T
    return np.stack([np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2)


def quadric_value(x: np.ndarray, p: np.ndarray, n: np.ndarray, h: np.ndarray) -> np.ndarray:
    """q at points x (k, 3) of the quadrics (p, n, h) (k, 3), (k, 3), (k, 3, 3): (k,)."""
    d = x - p
    return np.einsum("kj,kj->k", n, d) + 0.5 * np.einsum("ki,kij,kj->k", d, h, d)


def ray_root(v: np.ndarray, m: np.ndarray, p: np.ndarray, n: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The step t nearest 0 with q(v + t m) = 0 along unit directions m (k, 3) (nan where the ray misses)."""
    d = v - p
    c = quadric_value(v, p, n, h)
    b = np.einsum("kj,kj->k", n + np.einsum("kij,kj->ki", h, d), m)
    a = 0.5 * np.einsum("ki,kij,kj->k", m, h, m)
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -2.0 * c / (b + np.where(b >= 0, root, -root))  # the stable form of the root nearer 0
    return np.where((disc >= 0) & np.isfinite(t), t, np.nan)


def plane_quadric_root(
    v: np.ndarray,
    m: np.ndarray,
    plane: tuple[np.ndarray, np.ndarray],
    quadric: tuple[np.ndarray, np.ndarray, np.ndarray],
    convex: np.ndarray,
    min_rate: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The step t nearest 0 (k,) along unit directions m (k, 3) from v (k, 3) onto where a plane (normal,
    offset) (k, 3), (k,) meets a quadric (p, n, h): the zero of the max of the two (convex) or of the min
    (nan where none; the plane only where m meets it at a cosine of min_rate), and whether v lies outside."""
    normal, offset = plane
    df, rate = np.einsum("kj,kj->k", v, normal) - offset, np.einsum("kj,kj->k", m, normal)
    tf = -df / np.where(np.abs(rate) >= min_rate, rate, np.nan)
    tq = ray_root(v, m, *quadric)
    sign = np.where(convex, 1.0, -1.0)  # at the model's zero the other function is <= 0 (convex) or >= 0
    with np.errstate(invalid="ignore"):
        on_f = np.isfinite(tf) & (sign * quadric_value(v + np.nan_to_num(tf)[:, None] * m, *quadric) <= 1e-9)
        on_q = np.isfinite(tq) & (sign * (df + tq * rate) <= 1e-9)
        t = np.where(on_f & ~(on_q & (np.abs(tq) < np.abs(tf))), tf, np.where(on_q, tq, np.nan))
    q0 = quadric_value(v, *quadric)
    return t, np.where(convex, np.maximum(df, q0), np.minimum(df, q0)) > 0
