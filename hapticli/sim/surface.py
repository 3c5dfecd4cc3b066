"""The object's triangles as the simulated world queries them every frame: the first hit of a short segment
(the finger's axis, or a parallel one through a point of the pad's rim) and whether a point lies on the
surface. An axis-aligned box filter over the triangles near the last query, then compiled Moller-Trumbore
and barycentric tests over the few left.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh
from numba import njit

from hapticli.kinematics.rotations import cross3, dot3

NEAR_MARGIN = 0.01  # m the cached box of a surface query reaches beyond the query (see Surface)
EDGE_EPS = 1e-9  # barycentric slack of the segment-triangle test: a segment through a shared edge hits


class Surface:
    """Triangles of the object prepared for short segment queries (AABB filter + Moller-Trumbore)."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        tri = np.asarray(mesh.triangles, dtype=float)
        self.v0 = tri[:, 0]
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        self.normals = np.asarray(mesh.face_normals, dtype=float)
        self.lo = tri.min(axis=1)
        self.hi = tri.max(axis=1)
        self.bounds = (self.lo.min(axis=0), self.hi.max(axis=0))
        # per query kind: a box grown by NEAR_MARGIN and the triangles overlapping it (the pad moves a few
        # mm per frame, so the next query's box is usually inside and only these are tested again)
        self._near: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _overlapping(self, kind: str, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Indices (ascending) of the triangles whose bounding boxes overlap the box [lo, hi]."""
        near = self._near.get(kind)
        if near is None or (lo < near[0]).any() or (hi > near[1]).any():
            grown_lo, grown_hi = lo - NEAR_MARGIN, hi + NEAR_MARGIN
            near = (grown_lo, grown_hi, np.flatnonzero(((self.lo <= grown_hi) & (self.hi >= grown_lo)).all(axis=1)))
            self._near[kind] = near
        return _box_filter_kernel(self.lo, self.hi, near[2], lo, hi)

    def first_hit(self, origin: np.ndarray, direction: np.ndarray, length: float, kind: str = "segment"):
        """Nearest front-facing hit (distance, point, normal) of the segment, or None. `kind` names the
        caller's ray, which keeps its own cache of nearby triangles."""
        end = origin + length * direction
        seg_lo, seg_hi = np.minimum(origin, end), np.maximum(origin, end)
        if (seg_hi < self.bounds[0]).any() or (seg_lo > self.bounds[1]).any():
            return None
        cand = self._overlapping(kind, seg_lo, seg_hi)
        k, dist = _first_hit_kernel(self.v0, self.e1, self.e2, self.normals, cand, origin, direction, length)
        if k < 0:
            return None
        return dist, origin + dist * direction, self.normals[k]

    def on_surface(self, point: np.ndarray, tol: float) -> bool:
        """Whether the point lies on a triangle, give or take `tol` in and across its plane: a pad settled
        on a face's plane beyond the face's edge is not touching it."""
        cand = self._overlapping("point", point - tol, point + tol)
        if cand.size == 0:
            return False
        return _on_surface_kernel(self.v0, self.e1, self.e2, self.normals, cand, point, tol)


@njit(cache=True)
def _box_filter_kernel(lo: np.ndarray, hi: np.ndarray, cand: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray):
    """The candidates (ascending, kept so) whose bounding boxes [lo, hi] overlap the box."""
    keep = np.empty(len(cand), dtype=np.bool_)
    for i, c in enumerate(cand):
        keep[i] = (
            lo[c, 0] <= box_hi[0]
            and lo[c, 1] <= box_hi[1]
            and lo[c, 2] <= box_hi[2]
            and hi[c, 0] >= box_lo[0]
            and hi[c, 1] >= box_lo[1]
            and hi[c, 2] >= box_lo[2]
        )
    return cand[keep]


@njit(cache=True)
def _first_hit_kernel(
    v0: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    normals: np.ndarray,
    cand: np.ndarray,
    origin: np.ndarray,
    d: np.ndarray,
    length: float,
) -> tuple[int, float]:
    """Moller-Trumbore over the candidate triangles: (index, distance) of the nearest front-facing hit of
    the segment, (-1, inf) if none (compiled: the simulator asks every frame, over a few triangles). A
    segment through the edge two triangles share must hit one of them: the barycentric test allows
    EDGE_EPS, else rounding can put the hit just outside both (a pad descending onto a diagonal fell
    through the top of a box)."""
    best, best_s = -1, np.inf
    for c in cand:
        if dot3(normals[c], d) >= 0.0:
            continue  # front faces only
        pvec = cross3(d, e2[c])
        det = dot3(e1[c], pvec)
        if abs(det) <= 1e-15:
            continue
        tvec = origin - v0[c]
        qvec = cross3(tvec, e1[c])
        inv = 1.0 / det
        u, v, s = dot3(tvec, pvec) * inv, dot3(qvec, d) * inv, dot3(e2[c], qvec) * inv
        if u >= -EDGE_EPS and v >= -EDGE_EPS and u + v <= 1 + EDGE_EPS and 0 <= s <= length and s < best_s:
            best, best_s = c, s
    return best, best_s


@njit(cache=True)
def _on_surface_kernel(
    v0: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    normals: np.ndarray,
    cand: np.ndarray,
    point: np.ndarray,
    tol: float,
) -> bool:
    """Whether the point projects into one of the candidate triangles (barycentric u, v, give or take
    `tol`) and lies within `tol` of its plane."""
    for c in cand:
        a, b, n = e1[c], e2[c], normals[c]
        dv = point - v0[c]
        dist = dot3(dv, n)
        if abs(dist) > tol:
            continue
        p = dv - dist * n  # projection into the triangle's plane
        d11, d12, d22 = dot3(a, a), dot3(a, b), dot3(b, b)
        p1, p2 = dot3(p, a), dot3(p, b)
        den = d11 * d22 - d12 * d12
        u, v = (d22 * p1 - d12 * p2) / den, (d11 * p2 - d12 * p1) / den
        eps = tol / math.sqrt(max(d11, d22))
        if u >= -eps and v >= -eps and u + v <= 1 + eps:
            return True
    return False
