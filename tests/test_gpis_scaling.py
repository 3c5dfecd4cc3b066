"""The fast paths against the plain dense computation on small problems, method choice, memory guard."""

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh
from support.shapes import load_shape

from hapticli.errors import InputError
from hapticli.evaluation.metrics import mean_surface_gap
from hapticli.gpis import covariance, local, model
from hapticli.gpis.local import fit_local, split_leaves
from hapticli.gpis.model import Hyper, dense_bytes, fit
from hapticli.meshing.surface import mesh_field
from hapticli.reconstruction import DENSE_LIMIT, choose_method


def _bottle(n, seed=1):
    mesh = trimesh.creation.capsule(height=0.1, radius=0.03)
    points, faces = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return mesh, points, mesh.face_normals[faces]


def test_thin_plate_fast_mean_equals_the_plain_posterior_mean():
    _, p, n = _bottle(200)
    m = fit(p, n)
    x = np.random.default_rng(2).uniform(-0.1, 0.1, size=(500, 3))
    xn = m.frame.to_model(x)
    plain = covariance.prediction_cross(m.kernel, xn, m.Xv, m.Xg, "value") @ m.alpha + m.prior.value(xn)
    np.testing.assert_allclose(m(x), m.frame.value_scale * plain, rtol=1e-9, atol=1e-12)


def test_local_experts_match_the_exact_solution():
    _, p, n = _bottle(900)
    exact = fit(p, n)
    experts = fit_local(p, n, Hyper(), leaf_size=120)
    assert len(experts.experts) >= 8
    exact_mesh, grid, _ = mesh_field(exact, p, 64)
    local_mesh, _, _ = mesh_field(experts, p, 64)
    assert local_mesh.is_watertight
    assert mean_surface_gap(exact_mesh, local_mesh, 2000) < 0.1 * grid.h
    x = p[:300] + 0.002 * np.random.default_rng(0).normal(size=(300, 3))
    assert np.abs(experts(x) - exact(x)).max() < 0.1 * grid.h


def test_local_gradient_is_the_derivative_of_the_blend():
    _, p, n = _bottle(500)
    experts = fit_local(p, n, Hyper(), leaf_size=80)
    x = p[:50] + 0.004
    _, g = experts(x, grad=True)
    eps = 1e-6
    fd = np.column_stack([(experts(x + eps * e) - experts(x - eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6)


def test_leaves_partition_the_contacts():
    p = np.random.default_rng(0).normal(size=(1000, 3))
    leaves = split_leaves(p, 100)
    assert max(map(len, leaves)) <= 100
    assert np.array_equal(np.sort(np.concatenate(leaves)), np.arange(1000))


def test_no_expert_spans_separate_parts_of_the_surface():
    """An L bracket's faces are axis-aligned: a median split that cuts among contacts sharing a
    coordinate gives leaves interleaved over both plates, and one grown box held all 10^4 contacts."""
    plate = trimesh.creation.box(extents=(1.0, 0.6, 0.15))
    plate.apply_translation((0.0, 0.0, -0.425))
    wall = trimesh.creation.box(extents=(0.15, 0.6, 1.0))
    wall.apply_translation((-0.425, 0.0, 0.0))
    bracket = trimesh.util.concatenate([plate, wall])
    p, _ = trimesh.sample.sample_surface(bracket, 10_000, seed=0)
    leaves = split_leaves(p, 150)
    assert max(map(len, leaves)) <= 150
    centres, halves = local.expert_boxes(p, leaves, local.OVERLAP)
    held = [len(local.in_box(p, c, h)) for c, h in zip(centres, halves, strict=True)]
    assert max(held) <= 3 * np.median(held)


def test_no_leaf_straddles_two_faces_of_a_thin_box():
    """On the cracker box at 10^4 contacts, leaves of 39 contacts held strips of its front and back faces, 4 cm
    apart; their grown boxes took in both faces, 440-586 contacts where the median expert holds 84 (4x the
    cost of the whole fit). Leaves much wider than the median are split again."""
    mesh = load_shape("cracker box").mesh
    p, _ = trimesh.sample.sample_surface(mesh, 10_000, seed=0)
    leaves = split_leaves(p, local.LEAF_SIZE)
    assert max(map(len, leaves)) <= local.LEAF_SIZE
    assert np.array_equal(np.sort(np.concatenate(leaves)), np.arange(len(p)))
    centres, halves = local.expert_boxes(p, leaves, local.OVERLAP)
    held = [len(local.in_box(p, c, h)) for c, h in zip(centres, halves, strict=True)]
    assert max(held) <= 3 * np.median(held)


def test_points_in_boxes_are_those_of_the_plain_test_borders_included():
    rng = np.random.default_rng(4)
    points = rng.integers(0, 20, size=(3000, 3)).astype(float)  # many points exactly on box borders
    centres = rng.integers(0, 20, size=(40, 3)).astype(float)
    halves = rng.integers(1, 6, size=(40, 3)).astype(float)
    for got, c, h in zip(local.in_boxes(points, centres, halves), centres, halves, strict=True):
        np.testing.assert_array_equal(got, local.in_box(points, c, h))


def test_points_in_boxes_where_buckets_and_borders_round_differently():
    """Fractional coordinates, points placed on box borders as c +- h rounds them, a flat point set (one axis
    of zero extent), boxes reaching past the points and boxes of very different sizes: every set must be the
    plain test's."""
    rng = np.random.default_rng(5)
    centres = rng.uniform(-0.3, 1.3, size=(60, 3))
    halves = np.where(rng.random((60, 1)) < 0.2, 0.4, 0.02) * rng.uniform(0.5, 1.5, size=(60, 3))
    on_border = centres + halves * rng.choice([-1.0, 1.0], size=(60, 3))
    points = np.vstack([rng.uniform(0.0, 1.0, size=(4000, 3)), on_border, np.repeat(centres, 3, axis=0)])
    flat = points.copy()
    flat[:, 2] = 0.5
    for cloud in (points, flat):
        got = local.in_boxes(cloud, centres, halves)
        want = [local.in_box(cloud, c, h) for c, h in zip(centres, halves, strict=True)]
        assert sum(map(len, want)) > len(centres)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)


def test_the_outlier_test_of_a_leaf_equals_that_of_all_its_experts_contacts():
    """A local expert's leaf of at most 2/3 of its contacts takes its columns of L^-1 from a triangular solve,
    all contacts from the inverse: the two must give the same residuals."""
    _, p, n = _bottle(1500)
    experts = fit_local(p, n, Hyper())
    solved = 0
    for expert, leaf, members in zip(experts.experts, experts.leaves, experts.members, strict=True):
        own = np.flatnonzero(np.isin(members, leaf))
        solved += 3 * len(own) <= 2 * len(expert.Xv)
        np.testing.assert_allclose(
            model.loo_value_residuals(expert, own), model.loo_value_residuals(expert)[own], rtol=1e-9, atol=1e-12
        )
    assert solved >= 2


def test_residuals_of_the_fit_are_each_leafs_outlier_test_and_released_factors_keep_the_mean():
    """fit_local(residuals=True) computes each contact's leave-one-out residual in the fit, from its leaf's
    expert; variance=False then releases the factors: the same mean, and the variance is refused."""
    _, p, n = _bottle(1500)
    kept = fit_local(p, n, Hyper())
    released = fit_local(p, n, Hyper(), residuals=True, variance=False)
    want = np.zeros(len(p))
    for expert, leaf, members in zip(kept.experts, kept.leaves, kept.members, strict=True):
        np.testing.assert_array_equal(members[-len(leaf) :], leaf)  # the leaf last, its columns of L^-1 short
        want[leaf] = model.loo_value_residuals(expert, len(members) - len(leaf) + np.arange(len(leaf)))
    assert np.abs(want).min() > 0
    np.testing.assert_allclose(released.residuals, want, rtol=1e-12)  # BLAS kernels vary with alignment
    assert kept.residuals is None and all(e.factor.size == 0 for e in released.experts)
    x = p[:200] + 0.003 * np.random.default_rng(3).normal(size=(200, 3))
    for got, want in zip(released(x, grad=True), kept(x, grad=True), strict=True):  # threads add in any order
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert kept(x, var=True)[1].max() > 0
    with pytest.raises(InputError, match="without their variance"):
        released(x, var=True)


def test_leaves_split_coincident_points():
    p = np.zeros((300, 3))
    p[:, 0] = np.repeat([0.0, 1.0], 150)  # two clusters of identical points
    leaves = split_leaves(p, 100)
    assert max(map(len, leaves)) <= 100
    assert np.array_equal(np.sort(np.concatenate(leaves)), np.arange(300))


def test_uncovered_points_are_decided_by_the_background_expert():
    _, p, n = _bottle(400)
    experts = fit_local(p, n, Hyper(), leaf_size=100)
    far = np.array([[1.0, 1.0, 1.0]])
    assert not np.all(np.abs(experts.frame.to_model(far) - experts.centres) < experts.halves, axis=1).any()
    assert experts(far)[0] == pytest.approx(experts.background(far)[0])
    assert local.BACKGROUND_SIZE < 400 and len(experts.background.Xv) == local.BACKGROUND_SIZE


def test_method_choice(monkeypatch):
    assert choose_method(100, 3, True, "auto") == "dense"
    assert choose_method(DENSE_LIMIT + 1, 3, True, "auto") == "local"
    assert choose_method(50_000, 3, False, "auto") == "dense"  # the baseline is a global fit
    assert choose_method(100, 3, True, "local") == "local"
    import hapticli.reconstruction as rec

    monkeypatch.setattr(rec.psutil, "virtual_memory", lambda: SimpleNamespace(available=dense_bytes(1000, 3, True)))
    assert choose_method(1000, 3, True, "auto") == "local"  # would not fit: switch, do not get killed


def test_memory_estimate_and_guard(monkeypatch):
    # the covariance alone is (4N)^2 doubles
    assert dense_bytes(1000, 3, True) >= 8 * 4000**2
    assert dense_bytes(20_000, 3, True) > 50 * 2**30
    monkeypatch.setattr(model.psutil, "virtual_memory", lambda: SimpleNamespace(available=64 * 2**20))
    _, p, n = _bottle(1500)
    with pytest.raises(InputError, match="GiB"):
        fit(p, n)
