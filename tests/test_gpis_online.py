"""The online GPIS: observation blocks appended by a Cholesky update predict what a fresh fit predicts."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.gpis.hyper import Hyper
from hapticli.gpis.model import Frame, SpherePrior, diameter, fit_in_frame, make_kernel
from hapticli.gpis.online import OnlineGPIS

HYPER = Hyper()
CENTRE = np.array([0.3, 0.0, 0.05])


def _sphere(n: int, dim: int, seed: int, radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Points on a sphere around CENTRE (a circle in 2-D) and their outward normals, (n, dim) each."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return CENTRE[:dim] + radius * u, u


def _online(points: np.ndarray, prior: SpherePrior) -> OnlineGPIS:
    """An empty online model with the frame, and the kernel fit_in_frame would choose for these points."""
    dim = points.shape[1]
    frame = Frame(CENTRE[:dim], 0.2, 0.2)
    R = HYPER.margin * diameter(frame.to_model(points))
    return OnlineGPIS(frame, make_kernel("thin-plate", R, 0.5), dim, prior)


@pytest.mark.parametrize("dim", [2, 3])
def test_contacts_appended_one_by_one_predict_as_the_dense_fit(dim: int) -> None:
    points, normals = _sphere(12, dim, seed=dim)
    prior = SpherePrior(np.zeros(dim), 0.2)
    online = _online(points, prior)
    for p, n in zip(points, normals, strict=True):
        online.add(p[None], [0.0], HYPER.value_noise, p[None], n[None], HYPER.normal_noise)
    dense = fit_in_frame(points, normals, online.frame, HYPER, prior)
    assert pytest.approx(online.kernel.R) == dense.kernel.R
    x = _sphere(40, dim, seed=9, radius=0.07)[0]
    for got, want in zip(online(x, grad=True, var=True), dense(x, grad=True, var=True), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert online(x, var=True)[1].max() > 1e-6  # the comparison is not between two zero variances


def test_free_space_values_appended_equal_one_fresh_factorisation() -> None:
    points, normals = _sphere(8, 3, seed=1)
    free = CENTRE + np.array([[0.1, 0.0, 0.0], [0.0, 0.1, 0.02], [0.0, 0.0, 0.09]])
    prior = SpherePrior(np.zeros(3), 0.2)
    steps, fresh = _online(points, prior), _online(points, prior)
    for i in range(0, 8, 2):  # contacts two at a time, a free point after each pair
        steps.add(points[i : i + 2], [0.0, 0.0], HYPER.value_noise, points[i : i + 2], normals[i : i + 2], 0.05)
        if i // 2 < len(free):
            steps.add(free[i // 2][None], [0.01], 0.003)
    fresh.add(
        np.vstack([points, free]),
        np.r_[np.zeros(8), np.full(3, 0.01)],
        np.r_[np.full(8, HYPER.value_noise), np.full(3, 0.003)],
        points,
        normals,
        0.05,
    )
    x = _sphere(30, 3, seed=4, radius=0.08)[0]
    for got, want in zip(steps(x, grad=True, var=True), fresh(x, grad=True, var=True), strict=True):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # and the free points pull the field up to their observed value, away from the prior's
    assert np.all(np.abs(steps(free) - 0.01) < np.abs(prior_value(steps, free) - 0.01))


def prior_value(model: OnlineGPIS, x: np.ndarray) -> np.ndarray:
    return model.frame.value_scale * model.prior.value(model.frame.to_model(x))


def test_a_new_prior_only_changes_the_weights() -> None:
    points, normals = _sphere(10, 3, seed=2)
    old, new = SpherePrior(np.zeros(3), 0.2), SpherePrior(np.array([0.01, 0.0, 0.0]), 0.3)
    changed, direct = _online(points, old), _online(points, new)
    changed.add(points, np.zeros(10), HYPER.value_noise, points, normals, 0.05)
    direct.add(points, np.zeros(10), HYPER.value_noise, points, normals, 0.05)
    before = changed(points * 1.1)
    changed.set_prior(new)
    np.testing.assert_allclose(changed(points * 1.1), direct(points * 1.1), atol=1e-12)
    assert np.abs(before - changed(points * 1.1)).max() > 1e-6


def test_an_empty_model_is_its_prior() -> None:
    model = _online(_sphere(4, 2, seed=0)[0], SpherePrior(np.zeros(2), 0.25))
    x = CENTRE[:2] + np.array([[0.05, 0.0], [0.0, 0.0]])
    f, g, v = model(x, grad=True, var=True)
    np.testing.assert_allclose(f, prior_value(model, x))
    np.testing.assert_allclose(g, model.prior.grad(model.frame.to_model(x)))  # value_scale = scale
    np.testing.assert_allclose(v, model.frame.value_scale**2 * model.kernel.variance)
