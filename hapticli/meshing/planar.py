"""Planar data (the paper's planar arm): the plane of the contacts, the contour, and its extrusion.

When every contact lies in one plane, the 3-D problem is ill-posed across the plane; the shape is a 2-D
profile. The GPIS runs in plane coordinates, marching squares extracts the contour, and the STL is the
contour extruded by a depth (a closed prism), placed back in the input's frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely.geometry
import trimesh
from scipy.spatial import cKDTree
from skimage.measure import find_contours

from hapticli.errors import NumericalError
from hapticli.meshing.grid import Field, Grid, Progress, sample_near_surface
from hapticli.meshing.surface import BOX_MARGIN, box_around

# Out-of-plane spread (singular values of the centred points) relative to the in-plane spread that still
# counts as planar: a planar arm's measured contacts leave its plane by the sensor's noise (about 0.1 %),
# a 3-D exploration by tens of percent.
PLANAR_TOLERANCE = 1e-2


@dataclass(frozen=True)
class Plane:
    """origin + u * e1 + v * e2; normal = e1 x e2 (right-handed, so extrusion keeps outward normals)."""

    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.e1, self.e2)

    def to_plane(self, x: np.ndarray) -> np.ndarray:
        d = x - self.origin
        return np.column_stack([d @ self.e1, d @ self.e2])

    def vectors_to_plane(self, v: np.ndarray) -> np.ndarray:
        """In-plane components of vectors, renormalised (the out-of-plane part cannot be used in 2-D)."""
        p = np.column_stack([v @ self.e1, v @ self.e2])
        n = np.linalg.norm(p, axis=1, keepdims=True)
        return p / np.where(n > 1e-12, n, 1.0)

    def to_space(self, uv: np.ndarray, w: np.ndarray | float = 0.0) -> np.ndarray:
        return self.origin + uv[:, :1] * self.e1 + uv[:, 1:2] * self.e2 + np.asarray(w).reshape(-1, 1) * self.normal


def fit_plane(points: np.ndarray, normal: np.ndarray | None = None) -> Plane:
    """The best-fit plane of the points (or the plane with the given normal) through their centroid.

    The in-plane axes follow the base frame where they can: e1 and e2 are the two base axes with the
    longest projections onto the plane (in x, y, z order), so a planar arm working in y = 0 gets
    e1 = x and e2 = z, and its contours read like the paper's side views.
    """
    centre = points.mean(axis=0)
    if normal is None:
        _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
        normal = vt[2]
    normal = normal / np.linalg.norm(normal)
    projected = np.eye(3) - np.outer(normal, normal)  # rows: the base axes projected onto the plane
    first, second = sorted(np.argsort(-np.linalg.norm(projected, axis=1))[:2])
    e1 = projected[first] / np.linalg.norm(projected[first])
    e2 = projected[second] - (projected[second] @ e1) * e1
    return Plane(centre, e1, e2 / np.linalg.norm(e2))


def axis_name(v: np.ndarray) -> str:
    """'x', '-z', ... for a vector along a base axis, else its components."""
    i = int(np.argmax(np.abs(v)))
    if np.isclose(abs(v[i]), 1.0, atol=1e-3):
        return ("-" if v[i] < 0 else "") + "xyz"[i]
    return "(" + ", ".join(f"{c:.2f}" for c in v) + ")"


def is_planar(points: np.ndarray) -> bool:
    """All points in one plane, up to PLANAR_TOLERANCE of their extent (needs at least 3 points)."""
    if len(points) < 3:
        return False
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(s[0] > 0 and s[2] <= PLANAR_TOLERANCE * s[0])


def contour_field(
    field: Field, points2d: np.ndarray, resolution: int, progress: Progress | None = None
) -> tuple[list[np.ndarray], Grid]:
    """Closed contours (lists of (k, 2) vertices) of the zero level near the contacts, counter-clockwise
    around the inside."""
    lo, hi = box_around(points2d, None, BOX_MARGIN)
    grid = Grid.around(lo, hi, resolution)
    values, _ = sample_near_surface(field, grid, progress)
    if not (values.min() < 0 < values.max()):
        raise NumericalError("the implicit contour does not cross the sampling box")
    padded = np.pad(values, 1, constant_values=max(float(values.max()), grid.h))
    tree = cKDTree(points2d)
    contours = []
    for c in find_contours(padded, 0.0):
        xy = grid.lo + grid.h * (c - 1.0)
        if len(xy) < 4:
            continue
        if (tree.query(xy, k=1)[0] <= 3.0 * grid.h).any():
            contours.append(xy[:-1] if np.allclose(xy[0], xy[-1]) else xy)
    if not contours:
        raise NumericalError("no contour passes near the contacts")
    return contours, grid


def contours_to_polygons(contours: list[np.ndarray]) -> list[shapely.geometry.Polygon]:
    """Nest contours into polygons with holes: a ring inside an odd number of others is a hole."""
    rings = [shapely.geometry.Polygon(c).buffer(0) for c in contours]
    rings = [r for r in rings if r.area > 0]
    # nesting depth from a point on each ring's boundary (an interior point of a ring may lie in a hole)
    depth = [sum(o.contains(shapely.geometry.Point(r.exterior.coords[0])) for o in rings if o is not r) for r in rings]
    polys = []
    for i, outer in enumerate(rings):
        if depth[i] % 2:
            continue
        holes = [r for j, r in enumerate(rings) if depth[j] == depth[i] + 1 and outer.contains(r)]
        shape = outer
        for h in holes:
            shape = shape.difference(h)
        polys.extend(shape.geoms if hasattr(shape, "geoms") else [shape])
    return polys


def extrude(contours: list[np.ndarray], plane: Plane, depth: float) -> trimesh.Trimesh:
    """The contours' polygons extruded symmetrically about the plane by `depth`: a closed prism."""
    parts = []
    for poly in contours_to_polygons(contours):
        prism = trimesh.creation.extrude_polygon(poly, depth)
        uvw = prism.vertices
        prism.vertices = plane.to_space(uvw[:, :2], uvw[:, 2] - depth / 2)
        parts.append(prism)
    if not parts:
        raise NumericalError("the contour encloses no area")
    return trimesh.util.concatenate(parts)
