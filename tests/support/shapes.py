"""Objects of known shape for accuracy measurements: sized, touched with exact normals, scored.

The accuracy tests (tests/test_gpis_accuracy.py) and benchmarks/accuracy.py run the same experiment through
this one module, so a threshold in the tests and a number in the benchmark's table describe the same
thing: analytic shapes from trimesh.creation and real meshes from shared/meshes, scaled to a longest side,
touched at contacts sampled uniformly by area with the exact normal of the face each lies on, reconstructed,
and scored with Chamfer-L1 against the true mesh.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.evaluation.metrics import Directed, surface_metrics
from hapticli.evaluation.sampling import SurfaceSamples, sample_surface
from hapticli.io.meshes import load_mesh
from hapticli.reconstruction import ReconstructOptions, reconstruct
from support.shared import shared_mesh

LONGEST_SIDE = 0.15  # m: a graspable object, the scale the accuracy targets are stated at

TORUS_MAJOR, TORUS_MINOR = 1.0, 0.4


def _torus() -> tuple[trimesh.Trimesh, np.ndarray]:
    # The contacts' centroid lies in the hole, which ruins the positions-only baseline (GPIS.md): give it a
    # point on the tube's core circle instead, as `hapticli reconstruct --interior` would.
    mesh = trimesh.creation.torus(TORUS_MAJOR, TORUS_MINOR, major_sections=128, minor_sections=64)
    return mesh, np.array([[TORUS_MAJOR, 0.0, 0.0]])


# name -> (builder of the mesh and of the baseline's interior points (empty: the contacts' centroid), sharp edges)
ANALYTIC: dict[str, tuple[Callable[[], tuple[trimesh.Trimesh, np.ndarray]], bool]] = {
    "sphere": (lambda: (trimesh.creation.icosphere(subdivisions=5), np.empty((0, 3))), False),
    "box": (lambda: (trimesh.creation.box(extents=(1.0, 0.7, 0.5)), np.empty((0, 3))), True),
    "torus": (_torus, False),
}
# name -> (file in shared/meshes, sharp edges); see shared/meshes/SOURCES.md (units differ: all get rescaled)
MESH_FILES: dict[str, tuple[str, bool]] = {
    "mustard bottle": ("YcbMustardBottle.stl", False),
    "cracker box": ("YcbCrackerBox.stl", True),
    "stairs": ("stairs_round_plain_stairs.stl", True),
    "fandisk": ("fandisk.stl", True),
}
SHAPE_NAMES = (*ANALYTIC, *MESH_FILES)


@dataclass(frozen=True)
class KnownShape:
    """A true surface at test scale, and what the positions-only baseline may know about its inside."""

    name: str
    sharp: bool  # sharp edges (box, stairs...) vs smooth: the targets allow them twice the error
    mesh: trimesh.Trimesh  # centred on its bounding box, longest side `longest_side`
    interior: np.ndarray  # (k, 3) points inside for --no-normals; empty: the contacts' centroid

    @property
    def longest_side(self) -> float:
        return float(self.mesh.extents.max())

    def contacts(self, count: int, index: int = 0) -> SurfaceSamples:
        """Contact set `index` of `count` contacts: uniform by area, with the exact normals of their faces.

        Seeded by (count, index), so the tests and the benchmark touch every shape at the same places.
        """
        return sample_surface(self.mesh, count, np.random.SeedSequence((count, index)))


@dataclass(frozen=True)
class Recovery:
    """One reconstruction of a known shape from contacts, and how far it is from the truth."""

    mesh: trimesh.Trimesh
    chamfer_l1: float  # m, Occupancy Networks' definition (hapticli.evaluation.metrics)
    seconds: float  # wall time of reconstruct() alone (fit and meshing), not of the scoring

    @property
    def components(self) -> int:
        return len(self.mesh.split(only_watertight=False))


def _normalised(mesh: trimesh.Trimesh, interior: np.ndarray, longest_side: float) -> tuple[trimesh.Trimesh, np.ndarray]:
    """Centre on the bounding box and scale uniformly to `longest_side` (the meshes come in mixed units)."""
    transform = trimesh.transformations.scale_matrix(longest_side / float(mesh.extents.max()))
    transform[:3, 3] = -transform[0, 0] * mesh.bounds.mean(axis=0)
    placed = mesh.copy()
    placed.apply_transform(transform)
    return placed, trimesh.transform_points(interior, transform) if len(interior) else interior


def load_shape(name: str, longest_side: float = LONGEST_SIDE) -> KnownShape:
    """The shape called `name` (one of SHAPE_NAMES) at `longest_side`; real meshes come from shared/meshes."""
    if name in ANALYTIC:
        build, sharp = ANALYTIC[name]
        mesh, interior = build()
    elif name in MESH_FILES:
        file_name, sharp = MESH_FILES[name]
        mesh, interior = load_mesh(shared_mesh(file_name)), np.empty((0, 3))
    else:
        raise InputError(f"unknown shape '{name}' (choose {', '.join(SHAPE_NAMES)})")
    if not mesh.is_watertight:
        raise InputError(f"shape '{name}' is not watertight: no true inside to compare against")
    mesh, interior = _normalised(mesh, interior, longest_side)
    return KnownShape(name, sharp, mesh, interior)


def recover(
    shape: KnownShape,
    contacts: SurfaceSamples,
    normals: bool,
    resolution: int,
    samples: int = 100_000,
    seed: int = 0,
) -> Recovery:
    """Reconstruct `shape` from `contacts` (with their normals or positions only) and score it.

    Scored as evaluate_meshes scores (independent sample streams for the two surfaces), without the
    volumetric IoU and profile that it also computes and that would double the cost of a sparse trial.
    """
    interior = list(shape.interior) if not normals else []
    opts = ReconstructOptions(normals=normals, resolution=resolution, interior=interior)
    start = time.perf_counter()
    mesh = reconstruct(contacts.points, contacts.normals, opts).mesh
    seconds = time.perf_counter() - start
    rec_seed, ref_seed = np.random.SeedSequence(seed).spawn(2)
    got, truth = sample_surface(mesh, samples, rec_seed), sample_surface(shape.mesh, samples, ref_seed)
    metrics = surface_metrics(Directed.between(got, truth), Directed.between(truth, got))
    return Recovery(mesh, metrics.chamfer_l1, seconds)
