"""2-D profile metrics on sections with analytic answers.

Curves are sampled at the midpoints of `samples` equal arc-length pieces of spacing h; the distance
function is 1-Lipschitz along the curve, so each mean is within h/4 of the curve integral (and the
mean square, with Lipschitz constant 2 max d, within 2 max d h / 4).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from hapticli.errors import InputError
from hapticli.evaluation.evaluate import evaluate_meshes
from hapticli.evaluation.profile import (
    curve_length,
    distance_to_polylines,
    profile_metrics,
    sample_polylines,
    section_polylines,
)
from hapticli.evaluation.result import EvaluationSettings
from hapticli.evaluation.support import AxisPlane, SupportPlane
from hapticli.meshing.surface import HalfSpace

ARM_PLANE = AxisPlane(1, 0.0)  # the planar arm works in y = 0; its sections are in (x, z)
SAMPLES = 4096


def unit_block(shift_x: float = 0.0) -> trimesh.Trimesh:
    """[0, 1] x [-0.5, 0.5] x [0, 1] moved by shift_x: its y = 0 section is the unit square in (x, z)."""
    block = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    block.apply_translation((0.5 + shift_x, 0.0, 0.5))
    return block


def test_section_of_a_block_is_its_square() -> None:
    lines = section_polylines(unit_block(), ARM_PLANE)
    assert curve_length(lines) == pytest.approx(4.0)
    points = np.concatenate(lines)
    assert points.min(axis=0) == pytest.approx([0, 0]) and points.max(axis=0) == pytest.approx([1, 1])
    assert section_polylines(unit_block(), AxisPlane(1, 2.0)) == []


def test_squares_shifted_by_d() -> None:
    d = 0.2
    ref = section_polylines(unit_block(), ARM_PLANE)
    rec = section_polylines(unit_block(d), ARM_PLANE)
    p = profile_metrics(ref, rec, ARM_PLANE, samples=SAMPLES)
    h = 4.0 / SAMPLES
    # Per direction: (d [far edge] + d - d^2 [near edge] + 2 * d^2/2 [overhangs]) / 4 = d / 2.
    assert p.accuracy == pytest.approx(d / 2, abs=h / 4)
    assert p.completeness == pytest.approx(d / 2, abs=h / 4)
    assert p.chamfer_l1 == pytest.approx(d / 2, abs=h / 4)
    # Squares: (d^2 + d^2 - 4 d^3/3 + 2 d^3/3) / 4.
    assert p.chamfer_l2 == pytest.approx(d**2 / 2 - d**3 / 6, abs=2 * d * h / 4)
    assert p.hausdorff == pytest.approx(d, abs=h / 2)


def test_concentric_circles_and_a_contour_given_directly() -> None:
    r1, r2, n = 1.0, 1.25, 256
    # Cylinders along y: their y = 0 sections are regular n-gons with vertices on the circles.
    ref_mesh = trimesh.creation.cylinder(radius=r1, height=1.0, sections=n)
    ref_mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    ref = section_polylines(ref_mesh, ARM_PLANE)
    angle = np.linspace(0, 2 * np.pi, 2001)
    contour = [np.column_stack([r2 * np.cos(angle), r2 * np.sin(angle)])]
    p = profile_metrics(ref, contour, ARM_PLANE, samples=SAMPLES)
    h = max(curve_length(ref), curve_length(contour)) / SAMPLES
    low = r2 * np.cos(np.pi / 2000) - r1  # polygon radii lie in [r cos(pi / n), r]
    high = r2 - r1 * np.cos(np.pi / n)
    assert low - h / 4 <= p.chamfer_l1 <= high + h / 4
    assert low - h / 2 <= p.hausdorff <= high + h / 2
    assert p.reference_length == pytest.approx(2 * n * r1 * np.sin(np.pi / n))


def test_support_plane_drops_the_table_edge_from_the_reference() -> None:
    ref = section_polylines(unit_block(), ARM_PLANE)
    # What an arm coming from above traces: left wall, top, right wall, without the bottom edge.
    u_shape = [np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]])]
    table = SupportPlane(HalfSpace(np.array([0.0, 0.0, 1.0]), 0.0), 0.0)
    without = profile_metrics(ref, u_shape, ARM_PLANE, samples=SAMPLES)
    with_table = profile_metrics(ref, u_shape, ARM_PLANE, samples=SAMPLES, support=table)
    h = 4.0 / SAMPLES
    # The bottom edge is min(x, 1 - x) from the walls: mean 1/4 over a quarter of the perimeter.
    assert without.completeness == pytest.approx(1 / 16, abs=h / 4)
    assert without.accuracy == pytest.approx(0.0, abs=1e-12)
    assert without.chamfer_l1 == pytest.approx(1 / 32, abs=h / 8)
    assert without.hausdorff == pytest.approx(0.5, abs=h / 2)  # the middle of the bottom edge
    assert with_table.completeness == pytest.approx(0.0, abs=1e-12)
    assert with_table.reference_samples_kept == pytest.approx(SAMPLES * 3 / 4, abs=2)
    assert with_table.accuracy == pytest.approx(0.0, abs=1e-12)


def test_distance_to_polylines_is_exact() -> None:
    square = [np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])]
    points = np.array([[0.5, 0.5], [2.0, 2.0], [0.5, -3.0], [0.9, 0.5]])
    expected = [0.5, np.sqrt(2.0), 3.0, 0.1]
    assert distance_to_polylines(points, square) == pytest.approx(expected, abs=1e-12)
    samples = sample_polylines(square, 8)
    assert distance_to_polylines(samples, square) == pytest.approx(np.zeros(8), abs=1e-12)


def test_profile_inside_a_full_evaluation() -> None:
    plane = AxisPlane(1, 0.0)
    settings = EvaluationSettings(samples=2000, plane=plane, profile_samples=SAMPLES)
    result = evaluate_meshes(unit_block(0.1), unit_block(), settings)
    assert result.profile is not None and result.profile.chamfer_l1 == pytest.approx(0.05, abs=1e-3)
    with pytest.raises(InputError, match="does not cut the reference"):
        evaluate_meshes(unit_block(), unit_block(), EvaluationSettings(samples=2000, plane=AxisPlane(1, 3.0)))
    moved = unit_block()
    moved.apply_translation((0, 5.0, 0))
    missed = evaluate_meshes(moved, unit_block(), settings)
    assert missed.profile is None and "does not cross" in missed.profile_reason
