"""The reconstruction coloured by its distance to the reference, for MeshLab / CloudCompare / Open3D."""

from __future__ import annotations

import numpy as np
import trimesh
from matplotlib import colormaps

COLORMAP = "viridis"
# Colour scale top: this percentile of the distances, so one outlier does not wash out the rest.
SCALE_PERCENTILE = 99.0


def vertex_distances(mesh: trimesh.Trimesh, reference: trimesh.Trimesh) -> np.ndarray:
    """Exact (unsigned) distance of every vertex of `mesh` to the reference surface (not to samples)."""
    _, distance, _ = trimesh.proximity.closest_point(reference, mesh.vertices)
    return np.asarray(distance, dtype=np.float64)


def coloured_error_mesh(mesh: trimesh.Trimesh, distances: np.ndarray) -> tuple[trimesh.Trimesh, float]:
    """A copy of `mesh` with the distances as viridis vertex colours; returns it and the colour scale top."""
    top = float(np.percentile(distances, SCALE_PERCENTILE))
    scaled = np.clip(distances / top, 0.0, 1.0) if top > 0 else np.zeros_like(distances)
    rgba = (colormaps[COLORMAP](scaled) * 255).round().astype(np.uint8)
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
    out.visual.vertex_colors = rgba
    return out, top
