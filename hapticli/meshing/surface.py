"""The zero level of an implicit function as a watertight triangle mesh (marching cubes).

Watertight by construction: the sampled volume is padded with an 'outside' layer, so a surface clipped
by the grid box is closed there; components that no contact lies on are phantoms of the implicit
function far from the data and are dropped. A support plane (the table) is a half-space intersected
with the shape (f' = max(f, distance below the plane)), which closes the surface on the plane.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from hapticli.errors import NumericalError
from hapticli.meshing.grid import Field, Grid, Progress, sample_near_surface

log = logging.getLogger(__name__)

BOX_MARGIN = 0.15  # grid box = contacts' bounding box grown by this fraction of its longest side


@dataclass(frozen=True)
class HalfSpace:
    """Points with normal . x >= offset are kept (the object's side of a support plane)."""

    normal: np.ndarray
    offset: float

    def clip(self, field: Field) -> Field:
        """The field of the shape intersected with this half-space."""

        def clipped(x: np.ndarray) -> np.ndarray:
            return np.maximum(field(x), self.offset - x @ self.normal)

        return clipped

    def below(self, x: np.ndarray, tol: float = 0.0) -> np.ndarray:
        return x @ self.normal < self.offset - tol


def box_around(points: np.ndarray, support: HalfSpace | None = None, margin: float = BOX_MARGIN):
    """The sampling box: the contacts' bounding box plus a margin, reaching past a support plane."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = margin * float((hi - lo).max())
    lo, hi = lo - pad, hi + pad
    if support is not None:
        axis = int(np.argmax(np.abs(support.normal)))
        if np.isclose(abs(support.normal[axis]), 1.0):  # an axis-aligned table: make sure the box crosses it
            plane = support.offset * support.normal[axis]
            if support.normal[axis] > 0:
                lo[axis] = min(lo[axis], plane - pad)
            else:
                hi[axis] = max(hi[axis], plane + pad)
    return lo, hi


def surface_from_values(values: np.ndarray, grid: Grid) -> trimesh.Trimesh:
    """Marching cubes on the padded volume: every component is closed, even where the box cuts it."""
    if not (values.min() < 0 < values.max()):
        raise NumericalError("the implicit surface does not cross the sampling box: no surface to mesh")
    outside = max(float(values.max()), grid.h)
    padded = np.pad(values, 1, constant_values=outside)
    verts, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(grid.h,) * 3, allow_degenerate=False)
    verts += grid.lo - grid.h
    # with f < 0 inside, skimage's winding already gives outward normals (positive volume)
    return trimesh.Trimesh(verts, faces, process=True)


def keep_touched_components(mesh: trimesh.Trimesh, points: np.ndarray, tol: float) -> trimesh.Trimesh:
    """Drop components that no contact lies within `tol` of (phantoms far from the data)."""
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    if labels.max(initial=0) == 0:
        return mesh
    vertex_label = np.empty(len(mesh.vertices), dtype=labels.dtype)
    vertex_label[mesh.faces.ravel()] = np.repeat(labels, 3)
    distance, nearest = cKDTree(mesh.vertices).query(points, k=1)
    touched = np.unique(vertex_label[nearest[distance <= tol]])
    if not len(touched):
        raise NumericalError("no surface component passes near the contacts")
    dropped = labels.max() + 1 - len(touched)
    if dropped:
        log.info("dropped %d phantom component(s) far from every contact", dropped)
        mesh = mesh.submesh([np.flatnonzero(np.isin(labels, touched))], append=True)
    return mesh


def mesh_field(
    field: Field,
    points: np.ndarray,
    resolution: int,
    support: HalfSpace | None = None,
    progress: Progress | None = None,
) -> tuple[trimesh.Trimesh, Grid, int]:
    """Mesh the zero level of `field` around `points` (3-D): the mesh, its grid, nodes evaluated."""
    if support is not None:
        field = support.clip(field)
        if support.below(points, tol=1e-6).any():
            log.warning("some contacts lie below the support plane; the surface there is removed")
    lo, hi = box_around(points, support)
    grid = Grid.around(lo, hi, resolution)
    values, evaluated = sample_near_surface(field, grid, progress)
    mesh = surface_from_values(values, grid)
    mesh = keep_touched_components(mesh, points, tol=3.0 * grid.h)
    if not mesh.is_watertight:
        raise NumericalError.naming("the extracted surface is not watertight (try another {resolution})")
    return mesh, grid, evaluated
