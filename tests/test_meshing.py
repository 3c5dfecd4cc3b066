"""Meshing: coarse-to-fine sampling equals dense sampling, watertight output, phantoms, support plane."""

import numpy as np
import pytest

from hapticli.meshing.grid import Grid, sample_dense, sample_near_surface
from hapticli.meshing.planar import axis_name, extrude, fit_plane, is_planar
from hapticli.meshing.surface import HalfSpace, keep_touched_components, mesh_field, surface_from_values


def _two_spheres(x):
    """Signed distance to the union of a sphere at the origin and a small one at (0.2, 0, 0)."""
    return np.minimum(np.linalg.norm(x, axis=1) - 0.05, np.linalg.norm(x - [0.2, 0, 0], axis=1) - 0.02)


@pytest.mark.parametrize("dim", [2, 3])
def test_coarse_to_fine_matches_dense_signs_and_values_near_the_surface(dim):
    grid = Grid.around(-0.1 * np.ones(dim), np.r_[0.25, 0.1 * np.ones(dim - 1)], 96 if dim == 3 else 300)
    field = (lambda x: _two_spheres(np.column_stack([x, np.zeros(len(x))]))) if dim == 2 else _two_spheres
    fast, evaluated = sample_near_surface(field, grid)
    dense = sample_dense(field, grid)
    assert ((fast > 0) == (dense > 0)).all()
    near = np.abs(dense) < 2 * grid.h
    np.testing.assert_allclose(fast[near], dense[near], atol=1e-12)
    assert evaluated < 0.5 * dense.size


def test_evaluations_grow_with_the_surface_not_the_volume():
    counts = []
    for res in (64, 128):
        grid = Grid.around(-0.1 * np.ones(3), 0.1 * np.ones(3), res)
        counts.append(sample_near_surface(lambda x: np.linalg.norm(x, axis=1) - 0.07, grid)[1])
    assert counts[1] / counts[0] < 5.0  # about 4 for a surface; a volume would give 8


def test_surface_clipped_by_the_box_is_closed():
    grid = Grid.around(np.array([-0.1, -0.1, -0.03]), np.array([0.1, 0.1, 0.03]), 50)
    ball = sample_dense(lambda x: np.linalg.norm(x, axis=1) - 0.06, grid)  # cut by the box top and bottom
    mesh = surface_from_values(ball, grid)
    assert mesh.is_watertight and mesh.volume > 0


def test_phantom_components_are_dropped():
    grid = Grid.around(-0.1 * np.ones(3), np.array([0.25, 0.1, 0.1]), 70)
    mesh = surface_from_values(sample_dense(_two_spheres, grid), grid)
    assert len(mesh.split(only_watertight=False)) == 2
    contacts = np.array([[0.05, 0, 0], [0, 0.05, 0]])
    kept = keep_touched_components(mesh, contacts, tol=3 * grid.h)
    assert len(kept.split(only_watertight=False)) == 1 and kept.bounds[1, 0] < 0.06


def test_support_plane_closes_the_surface_and_removes_what_is_below():
    points = np.random.default_rng(0).normal(size=(40, 3))
    points = 0.05 * points / np.linalg.norm(points, axis=1, keepdims=True)
    points = points[points[:, 2] > 0.01]
    mesh, _, _ = mesh_field(
        lambda x: np.linalg.norm(x, axis=1) - 0.05, points, 60, HalfSpace(np.array([0, 0, 1.0]), 0.0)
    )
    assert mesh.is_watertight
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-6)
    assert mesh.volume == pytest.approx(2 / 3 * np.pi * 0.05**3, rel=0.03)


def test_planar_detection_and_extrusion_is_a_closed_prism():
    a = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.column_stack([np.cos(a), np.zeros_like(a), np.sin(a)])
    wobble = [0, 1, 0] * np.random.default_rng(1).normal(size=(40, 1))
    assert is_planar(ring) and is_planar(ring + 1e-3 * wobble)  # sensor noise off a planar arm's plane
    assert not is_planar(ring + 0.05 * wobble)  # a 3-D exploration
    plane = fit_plane(ring)
    uv = plane.to_plane(ring)
    hole = 0.5 * uv[::-1]
    prism = extrude([uv, hole], plane, 0.3)
    assert prism.is_watertight and prism.volume > 0
    expected = 0.5 * abs(np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1]))
    assert prism.volume == pytest.approx(0.75 * expected * 0.3, rel=1e-6)
    assert np.abs(np.abs(prism.vertices @ plane.normal) - 0.15).max() < 1e-9


def test_plane_axes_follow_the_base_frame():
    """A planar arm in y = 0: contours in (x, z), like the paper's side views."""
    pts = np.random.default_rng(2).normal(size=(30, 3)) * [1, 0, 1]
    plane = fit_plane(pts)
    assert axis_name(plane.e1) == "x" and axis_name(plane.e2) == "z"
    np.testing.assert_allclose(plane.to_plane(pts), pts[:, [0, 2]] - pts.mean(axis=0)[[0, 2]], atol=1e-12)
