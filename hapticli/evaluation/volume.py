"""Volumetric IoU of two closed meshes, exactly, from manifold3d boolean volumes.

Occupancy Networks estimate IoU from random points in a box; the boolean intersection gives the same quantity
without sampling noise (and in milliseconds, where ray-parity inside tests take minutes per 100k points).
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d
import numpy as np
import trimesh

METHOD = "exact: |A and B| / |A or B| from manifold3d boolean volumes (no sampling)"


@dataclass(frozen=True)
class VolumeIoU:
    """The IoU, or None with the reason it cannot be computed."""

    iou: float | None
    intersection_volume: float | None
    union_volume: float | None
    reason: str | None = None


def closed_problem(mesh: trimesh.Trimesh, name: str) -> str | None:
    """Why `mesh` does not bound a volume (None when it does)."""
    if not mesh.is_watertight:
        return f"{name} is not watertight (it has boundary or non-manifold edges)"
    if not mesh.is_winding_consistent:
        return f"{name} has inconsistent triangle winding"
    if mesh.volume <= 0.0:
        return f"{name} is inside out (negative volume)"
    return None


def _manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    return manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64),
        )
    )


def volumetric_iou(reconstruction: trimesh.Trimesh, reference: trimesh.Trimesh) -> VolumeIoU:
    """IoU when both meshes are closed; otherwise the reason why not."""
    for mesh, name in ((reconstruction, "the reconstruction"), (reference, "the reference")):
        problem = closed_problem(mesh, name)
        if problem:
            return VolumeIoU(None, None, None, problem)
    solids = []
    for mesh, name in ((reconstruction, "the reconstruction"), (reference, "the reference")):
        solid = _manifold(mesh)
        if solid.status() != manifold3d.Error.NoError:
            return VolumeIoU(None, None, None, f"manifold3d rejects {name}: {solid.status().name}")
        solids.append(solid)
    intersection = (solids[0] ^ solids[1]).volume()
    union = solids[0].volume() + solids[1].volume() - intersection
    return VolumeIoU(intersection / union, intersection, union)
