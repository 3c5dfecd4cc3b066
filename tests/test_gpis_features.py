"""Issue 14's behaviours of the reconstruction: noise learned from the data, an outlying contact ignored,
sharp edges from planar faces, and new options' bad values refused."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.gpis.hyper import Hyper
from hapticli.gpis.select import select_noise
from hapticli.io.contacts import Contacts, write_contacts
from hapticli.meshing.surface import HalfSpace
from hapticli.reconstruction import ReconstructOptions, reconstruct

RADIUS = 0.07


def _sphere(n: int, value_noise: float = 0.0, normal_noise: float = 0.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    normals = u + rng.normal(0.0, normal_noise, u.shape)
    return RADIUS * u + rng.normal(0.0, value_noise, u.shape), normals / np.linalg.norm(normals, axis=1)[:, None]


@pytest.mark.parametrize(("value_noise", "normal_noise"), [(0.5e-3, 0.02), (2e-3, 0.05)])
def test_noise_selection_recovers_a_known_noise_level(value_noise, normal_noise):
    points, normals = _sphere(300, value_noise, normal_noise)
    chosen = select_noise(points, normals, Hyper())
    assert chosen.value_noise == pytest.approx(value_noise, rel=0.25)
    # normalising removes the radial part of the noise: 2 of 3 components remain
    assert chosen.normal_noise == pytest.approx(normal_noise * np.sqrt(2 / 3), rel=0.35)
    assert not chosen.note


def test_noise_selection_guards_against_no_noise_at_all():
    points, normals = _sphere(100)
    chosen = select_noise(points, normals, Hyper())
    assert chosen.note  # clipped to the guard's range, not a zero noise
    assert chosen.value_noise > 0 and chosen.normal_noise > 0


def test_hyper_auto_reports_what_it_chose():
    points, normals = _sphere(80, 1e-3, 0.03)
    rec = reconstruct(points, normals, ReconstructOptions(resolution=32, hyper_mode="auto"))
    assert rec.noise is not None and rec.noise.value_noise == pytest.approx(1e-3, rel=0.5)
    assert rec.hyper.value_noise == pytest.approx(rec.noise.fit_value_noise)
    assert reconstruct(points, normals, ReconstructOptions(resolution=32)).noise is None


def _radial_error(mesh: trimesh.Trimesh, direction: np.ndarray) -> float:
    """Distance from the true sphere where the mesh crosses the ray from the centre along direction."""
    hits, _, _ = mesh.ray.intersects_location([np.zeros(3)], [direction])
    return float(np.abs(np.linalg.norm(hits, axis=1) - RADIUS).max())


@pytest.mark.parametrize(("n", "method"), [(100, "dense"), (1500, "local")])
def test_a_planted_outlier_does_not_move_the_surface_more_than_its_noise(n, method):
    points, normals = _sphere(n, 1e-3, 0.02)
    where = normals[0]
    opts = ReconstructOptions(resolution=64, method=method)
    clean = reconstruct(points, normals, opts).mesh
    planted = np.vstack([points, (RADIUS + 0.015) * where]), np.vstack([normals, where])  # a false make 15 mm out
    rec = reconstruct(*planted, opts)
    assert list(rec.outliers) == [n]
    assert _radial_error(rec.mesh, where) <= _radial_error(clean, where) + 1e-3  # within the 1 mm noise


def _box_contacts(n: int, extents=(0.1, 0.1, 0.1)):
    mesh = trimesh.creation.box(extents=extents)
    points, face = trimesh.sample.sample_surface_even(mesh, n, seed=4)
    return points, mesh.face_normals[face]


def _edges_and_corners(extents) -> tuple[np.ndarray, np.ndarray]:
    """Points along all 12 edges of a centred box (up to 10 % of each edge from its ends) (108, 3), and its
    8 corners (8, 3)."""
    half = np.asarray(extents) / 2
    t = np.linspace(-0.9, 0.9, 9)
    along = [np.column_stack([t, np.full(9, a), np.full(9, b)]) for a in (-1, 1) for b in (-1, 1)]
    edges = np.vstack([np.roll(e, k, axis=1) for k in range(3) for e in along]) * half
    return edges, np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half


def _gaps(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    return trimesh.proximity.closest_point(mesh, points)[1]


def test_sharp_features_keep_a_cubes_edges_within_a_millimetre():
    points, normals = _box_contacts(60)
    edges, corners = _edges_and_corners((0.1, 0.1, 0.1))
    for sharp, bound in ((True, 1e-3), (False, None)):
        mesh = reconstruct(points, normals, ReconstructOptions(sharp=sharp)).mesh
        gap = _gaps(mesh, np.vstack([edges, corners]))
        if sharp:
            assert mesh.is_watertight
            assert gap.max() <= bound, f"edges and corners up to {1e3 * gap.max():.2f} mm from the surface"
        else:
            assert gap.max() > 2e-3  # without it the smooth field rounds them: the test can fail


def test_sharp_features_keep_a_thin_boxs_edges_within_a_millimetre_and_on_the_mesh():
    # the cracker box's proportions: its narrow faces get a few contacts each, in a strip
    extents = (0.1, 0.077, 0.033)
    points, normals = _box_contacts(100, extents)
    edges, corners = _edges_and_corners(extents)
    mesh = reconstruct(points, normals, ReconstructOptions()).mesh
    gap = _gaps(mesh, np.vstack([edges, corners]))
    assert mesh.is_watertight
    assert gap.max() <= 1e-3, f"edges and corners up to {1e3 * gap.max():.2f} mm from the surface"
    assert np.median(_gaps(mesh, edges)) <= 1e-5  # the crease lines themselves lie on the mesh
    smooth = reconstruct(points, normals, ReconstructOptions(sharp=False)).mesh
    assert _gaps(smooth, edges).max() > 2e-3


def _l_bracket() -> trimesh.Trimesh:
    """A plate 22.5 mm thick with a wall of the same thickness on one end, 0.15 m long and high."""
    plate = trimesh.creation.box(extents=(0.15, 0.09, 0.0225))
    plate.apply_translation((0.0, 0.0, -0.06375))
    wall = trimesh.creation.box(extents=(0.0225, 0.09, 0.15))
    wall.apply_translation((-0.06375, 0.0, 0.0))
    return trimesh.boolean.union([plate, wall], engine="manifold")


def test_sharp_features_keep_an_l_brackets_thin_plate_flat():
    # the plate's far side lies 22.5 mm behind the nearest contacts of a vertex on its bottom: it is not that
    # vertex's face, and where the smooth field bulges out of the bottom between its contacts it comes back
    bracket = _l_bracket()
    points, face = trimesh.sample.sample_surface_even(bracket, 100, seed=0)
    truth = trimesh.sample.sample_surface_even(bracket, 5000, seed=1)[0]
    for sharp in (True, False):
        mesh = reconstruct(points, bracket.face_normals[face], ReconstructOptions(sharp=sharp)).mesh
        out, back = _gaps(bracket, mesh.vertices).mean(), _gaps(mesh, truth).mean()
        if sharp:
            assert mesh.is_watertight
            # before the far side was told apart, and bulges pulled in further: 0.49 and 0.25 mm
            assert out <= 0.35e-3 and back <= 0.2e-3, f"mean distances {1e3 * out:.2f} mm out, {1e3 * back:.2f} mm back"
        else:
            assert min(out, back) > 1e-3  # the smooth field rounds every edge: the test can fail


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_sharp_features_of_a_box_on_its_support_plane_compute_no_invalid_values():
    # the table clips the field exactly flat, so some vertex normals are exactly perpendicular to a side
    # face's normal: a plane that the normal never meets must not enter the arithmetic as inf x 0
    points, normals = _box_contacts(60)
    above = points[:, 2] > -0.05 + 1e-6
    table = HalfSpace(np.array([0.0, 0.0, 1.0]), -0.05)
    mesh = reconstruct(points[above], normals[above], ReconstructOptions(support=table)).mesh
    assert mesh.is_watertight


@pytest.mark.parametrize(("args", "flag"), [(["--hyper", "learn"], "--hyper"), (["--method", "fast"], "--method")])
def test_bad_choice_is_one_line_exit_2(tmp_path, args, flag):
    points, normals = _sphere(30)
    src = tmp_path / "c.ply"
    write_contacts(src, Contacts(points, normals))
    r = CliRunner().invoke(cli, ["reconstruct", str(src), "-o", str(tmp_path / "m.stl"), *args])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and r.output.startswith("error:"), r.output
    assert flag in r.output and not (tmp_path / "m.stl").exists()
