"""Volumetric IoU: exact on similar solids, and against an independent Monte Carlo winding-number estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from support.shared import shared_mesh

from hapticli.evaluation.volume import volumetric_iou


def winding_number(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Generalised winding number (sum of signed solid angles / 4 pi, van Oosterom-Strackee): 1 inside."""
    total = np.zeros(len(points))
    tri = mesh.triangles
    for lo in range(0, len(points), 2000):
        p = points[lo : lo + 2000, None, None, :]
        a, b, c = (tri[None, :, i, :] - p[:, :, 0, :] for i in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ijk,ijk->ij", a, b) * lc
            + np.einsum("ijk,ijk->ij", b, c) * la
            + np.einsum("ijk,ijk->ij", c, a) * lb
        )
        total[lo : lo + 2000] = (2 * np.arctan2(det, den)).sum(axis=1) / (4 * math.pi)
    return total


def test_concentric_similar_spheres_give_the_cubed_radius_ratio() -> None:
    r1, r2 = 0.04, 0.05
    result = volumetric_iou(trimesh.creation.icosphere(3, radius=r1), trimesh.creation.icosphere(3, radius=r2))
    assert result.reason is None
    assert result.iou == pytest.approx((r1 / r2) ** 3, rel=1e-9)


def test_box_and_shifted_box() -> None:
    a = trimesh.creation.box(extents=(2.0, 1.0, 1.0))
    b = a.copy()
    b.apply_translation((0.5, 0, 0))
    # overlap 1.5 x 1 x 1 of two 2 x 1 x 1 boxes: 1.5 / (4 - 1.5)
    assert volumetric_iou(a, b).iou == pytest.approx(1.5 / 2.5, rel=1e-9)


def test_open_or_inverted_meshes_say_why_not() -> None:
    box = trimesh.creation.box()
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:])
    result = volumetric_iou(open_box, box)
    assert result.iou is None and "reconstruction is not watertight" in result.reason
    inverted = trimesh.Trimesh(box.vertices, box.faces[:, ::-1])
    result = volumetric_iou(box, inverted)
    assert result.iou is None and "reference is inside out" in result.reason


def test_agrees_with_monte_carlo_winding_numbers_on_a_real_mesh() -> None:
    reference = trimesh.load(shared_mesh("stairs_round_plain_stairs.stl"))  # 320 triangles
    reference.apply_scale(0.001)
    moved = reference.copy()
    moved.apply_transform(trimesh.transformations.rotation_matrix(0.3, (0, 0, 1), reference.centroid))
    moved.apply_translation((0.004, 0.002, -0.003))
    exact = volumetric_iou(moved, reference)
    lo = np.minimum(moved.bounds[0], reference.bounds[0])
    hi = np.maximum(moved.bounds[1], reference.bounds[1])
    points = np.random.default_rng(7).uniform(lo, hi, size=(10_000, 3))
    in_a, in_b = winding_number(moved, points) > 0.5, winding_number(reference, points) > 0.5
    either = np.count_nonzero(in_a | in_b)
    estimate = np.count_nonzero(in_a & in_b) / either
    standard_error = math.sqrt(estimate * (1 - estimate) / either)
    assert abs(exact.iou - estimate) <= 4 * standard_error
    assert exact.union_volume == pytest.approx(moved.volume + reference.volume - exact.intersection_volume)
