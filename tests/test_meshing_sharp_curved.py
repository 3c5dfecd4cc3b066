"""Creases where a planar face meets a curved surface (a cylinder's caps and side): the curved side's local
quadric (hapticli/meshing/quadric.py) and the reconstruction's rims."""

from __future__ import annotations

import numpy as np
import trimesh

from hapticli.meshing.quadric import fit_hessians, plane_quadric_root, ray_root
from hapticli.reconstruction import ReconstructOptions, reconstruct

RADIUS, HEIGHT = 0.05, 0.1


def _side_contacts(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a, z = rng.uniform(0.0, 0.6, n), rng.uniform(-0.02, 0.02, n)
    normals = np.column_stack([np.cos(a), np.sin(a), np.zeros(n)])
    return np.column_stack([RADIUS * normals[:, :2], z]), normals


def test_a_quadric_of_a_cylinders_side_contacts_is_the_cylinder():
    points, normals = _side_contacts(8)
    h = fit_hessians(points, normals, np.arange(8)[None, :])[0]
    assert np.allclose(h, np.diag([1.0, 1.0, 0.0]) / RADIUS, atol=0.01 / RADIUS)
    # from outside the cylinder, straight in towards its axis: the step lands on the side
    start = np.array([[1.05 * RADIUS * np.cos(0.3), 1.05 * RADIUS * np.sin(0.3), 0.01]])
    inward = -np.array([[np.cos(0.3), np.sin(0.3), 0.0]])
    quadric = (points[:1], normals[:1], h[None])
    t = ray_root(start, inward, *quadric)
    assert abs(np.hypot(*(start + t[:, None] * inward)[0, :2]) - RADIUS) < 1e-6
    # a vertex of a rounded rim, 2 mm in from the side and 1 mm below a cap, moved out along the diagonal:
    # it reaches the cap's plane first, inside the side, and stops there (the convex model is their max)
    top = 0.02
    cap = (np.array([[0.0, 0.0, 1.0]]), np.array([top]))
    radial = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    vertex = ((RADIUS - 2e-3) * radial + np.array([0.0, 0.0, top - 1e-3]))[None]
    diagonal = ((radial + np.array([0.0, 0.0, 1.0])) / np.sqrt(2.0))[None]
    t, outside = plane_quadric_root(vertex, diagonal, cap, quadric, np.array([True]), 0.3)
    assert abs(t[0] - np.sqrt(2.0) * 1e-3) < 1e-9
    assert not outside[0]


def test_sharp_features_keep_a_cylinders_rims():
    # the caps are planar faces, the side is not: the smooth field rounds the rims by 1-6 mm unless the side
    # is continued up to the caps' planes
    cylinder = trimesh.creation.cylinder(radius=RADIUS, height=HEIGHT, sections=128)
    points, face = trimesh.sample.sample_surface_even(cylinder, 100, seed=0)
    a = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
    rims = np.vstack(
        [np.column_stack([RADIUS * np.cos(a), RADIUS * np.sin(a), np.full_like(a, z)]) for z in (-0.05, 0.05)]
    )
    for sharp in (True, False):
        mesh = reconstruct(points, cylinder.face_normals[face], ReconstructOptions(sharp=sharp)).mesh
        gap = trimesh.proximity.closest_point(mesh, rims)[1]
        if sharp:
            assert mesh.is_watertight
            # before the side was continued: a median of 1.23 mm, up to 6.2 mm
            assert np.median(gap) <= 0.5e-3 and gap.max() <= 1.5e-3, f"rims {1e3 * np.median(gap):.2f} mm off"
        else:
            assert np.median(gap) > 1.5e-3  # the smooth field rounds them: the test can fail
