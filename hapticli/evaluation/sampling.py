"""Seeded, area-uniform surface samples with the normal of the triangle each sample lies on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class SurfaceSamples:
    """Points on a surface and the unit normals of their triangles (N, 3) each."""

    points: np.ndarray
    normals: np.ndarray


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int | np.random.SeedSequence) -> SurfaceSamples:
    """`count` points uniformly by area: the same seed gives the same points, so results are repeatable."""
    points, face_index = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return SurfaceSamples(points=np.asarray(points, dtype=np.float64), normals=mesh.face_normals[face_index])
