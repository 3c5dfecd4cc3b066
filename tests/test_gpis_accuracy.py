"""Issue 2's accuracy bar: known shapes recovered from contacts with exact normals.

Every shape (sphere, box, torus from trimesh.creation; the mustard bottle, cracker box, stairs and fandisk from
shared/meshes) is scaled to 0.15 m on its longest side (tests/support/shapes.py, shared with
benchmarks/accuracy.py, which prints the full table).

- 100 contacts, default resolution, Chamfer-L1 over 100k samples: at most 1 % of the longest side on smooth
  shapes and 2 % on sharp-edged ones.
- 15 contacts, the mean over 5 random contact sets: closer to the truth with normals than positions only.
  For time (about 40 s for the whole file on 2 cores) these comparisons mesh at resolution 64 and score
  with 30k samples instead of 128 and 100k. Measured: resolution 64 moves the sphere's mean error by
  0.005 % of the side; 30k samples add the sample-spacing bias of the nearest-neighbour distances to both
  errors alike (+0.2 % on the sphere, less elsewhere), which moves their ratio towards 1 (sphere 0.57 ->
  0.69), so the comparison only gets harder. The nearest-neighbour search, not the reconstruction, is
  what costs: on a poor (baseline) surface it grows with the square of the samples (seconds at 100k).
- Every output with normals is watertight and in one piece. Positions-only outputs are watertight; with
  15 contacts the baseline sometimes leaves an object in two pieces (benchmarks/accuracy.py counts them).

Seeds are fixed (KnownShape.contacts: set k of n contacts from SeedSequence((n, k)), scoring seed 0).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from support.shapes import SHAPE_NAMES, KnownShape, load_shape, recover

DEFAULT_RESOLUTION = 128
SMOOTH_TOLERANCE, SHARP_TOLERANCE = 0.01, 0.02  # Chamfer-L1 / longest side with 100 contacts
SPARSE_CONTACTS, SPARSE_SETS = 15, 5
SPARSE_RESOLUTION, SPARSE_SAMPLES = 64, 30_000


@functools.cache
def shape(name: str) -> KnownShape:
    return load_shape(name)


def assert_one_closed_piece(mesh, what: str) -> None:
    assert mesh.is_watertight, f"{what}: not watertight"
    pieces = len(mesh.split(only_watertight=False))
    assert pieces == 1, f"{what}: {pieces} components for one object"


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_100_contacts_with_normals_recover_the_shape(name: str) -> None:
    known = shape(name)
    rec = recover(known, known.contacts(100), True, DEFAULT_RESOLUTION)
    assert_one_closed_piece(rec.mesh, name)
    tolerance = SHARP_TOLERANCE if known.sharp else SMOOTH_TOLERANCE
    relative = rec.chamfer_l1 / known.longest_side
    assert relative <= tolerance, f"{name}: Chamfer-L1 {100 * relative:.2f} % > {100 * tolerance:g} %"


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_15_contacts_closer_with_normals_than_without(name: str) -> None:
    known = shape(name)
    errors: dict[bool, list[float]] = {True: [], False: []}
    for k in range(SPARSE_SETS):
        contacts = known.contacts(SPARSE_CONTACTS, k)
        for normals in (True, False):
            rec = recover(known, contacts, normals, SPARSE_RESOLUTION, samples=SPARSE_SAMPLES)
            if normals:
                assert_one_closed_piece(rec.mesh, f"{name}, set {k}")
            else:
                assert rec.mesh.is_watertight, f"{name}, set {k}, positions only: not watertight"
            errors[normals].append(rec.chamfer_l1)
    with_normals, without = np.mean(errors[True]), np.mean(errors[False])
    assert with_normals < without, (
        f"{name}: mean Chamfer-L1 with normals {1e3 * with_normals:.2f} mm, without {1e3 * without:.2f} mm"
    )


@pytest.mark.parametrize("name", SHAPE_NAMES)
def test_known_shape_is_scaled_and_touched_on_its_surface_from_outside(name: str) -> None:
    """The yardstick itself: size, centring, contacts on the surface, normals outward, interior inside."""
    known = shape(name)
    assert known.longest_side == pytest.approx(0.15, rel=1e-12)
    np.testing.assert_allclose(known.mesh.bounds.mean(axis=0), 0.0, atol=1e-12)
    contacts = known.contacts(15, 0)
    assert np.array_equal(contacts.points, known.contacts(15, 0).points)  # repeatable
    assert not np.array_equal(contacts.points, known.contacts(15, 1).points)  # sets differ
    _, distance, _ = known.mesh.nearest.on_surface(contacts.points)
    assert distance.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(contacts.normals, axis=1), 1.0, atol=1e-9)
    eps = 1e-4  # m, well below any wall thickness of these shapes
    assert not known.mesh.contains(contacts.points + eps * contacts.normals).any()
    assert known.mesh.contains(contacts.points - eps * contacts.normals).all()
    if len(known.interior):
        assert known.mesh.contains(known.interior).all()
