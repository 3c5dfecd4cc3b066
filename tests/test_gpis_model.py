"""The fitted model: interpolation of the data, gradients, variance, and honest failures."""

import logging

import numpy as np
import pytest

from hapticli.errors import InputError, NumericalError
from hapticli.gpis.model import Hyper, diameter, fit, fit_in_frame, loo_value_residuals, model_frame


def _sphere(n, radius=0.075, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return radius * p, p


@pytest.mark.parametrize("kernel", ["thin-plate", "matern52", "squared-exponential"])
def test_fits_values_and_normals_at_the_contacts(kernel):
    P, N = _sphere(60)
    model = fit(P, N, kernel=kernel, value_noise=1e-5, normal_noise=1e-3)
    f, g = model(P, grad=True)
    assert np.abs(f).max() < 1e-4  # metres: the contacts are on the zero level
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", g, N).min() > 0.99
    assert (model(1.5 * P) > 0).all() and model(np.zeros((1, 3)))[0] < 0


def test_gradient_is_the_derivative_of_the_mean():
    P, N = _sphere(40)
    model = fit(P, N)
    x = np.random.default_rng(1).normal(size=(20, 3)) * 0.05
    _, g = model(x, grad=True)
    eps = 1e-6
    fd = np.column_stack([(model(x + eps * e) - model(x - eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7)


def test_variance_is_small_at_contacts_and_grows_away():
    """Within the kernel's range R (the thin-plate kernel is only a covariance there)."""
    P, N = _sphere(60)
    model = fit(P, N)
    _, v_on = model(P, var=True)
    _, v_off = model(np.array([[0.0, 0.0, 0.12], [0.1, 0.05, 0.0]]), var=True)
    assert (v_on >= 0).all() and v_on.max() < 1e-2 * v_off.min()


def test_positions_only_baseline_has_inside_and_outside():
    P, _ = _sphere(80)
    model = fit(P, None)
    assert model(np.zeros((1, 3)))[0] < 0 and model(np.array([[0.2, 0, 0]]))[0] > 0
    assert np.abs(model(P)).max() < 1e-2


def test_indefinite_covariance_is_an_error_not_a_wrong_answer(caplog):
    P, N = _sphere(50)
    with caplog.at_level(logging.WARNING, logger="hapticli"), pytest.raises(NumericalError, match="positive definite"):
        fit(P, N, margin=1.0001, value_noise=1e-9, normal_noise=1e-9)
    assert "may be indefinite" in caplog.text


def test_bad_arguments():
    P, N = _sphere(10)
    with pytest.raises(InputError):
        fit(P, N, margin=0.9)
    with pytest.raises(InputError):
        fit(P, N, value_noise=0)
    with pytest.raises(InputError, match="same position"):
        fit(np.zeros((3, 3)), N[:3])


def test_diameter_is_exact_for_large_sets():
    P, _ = _sphere(500)
    brute = max(np.linalg.norm(P - p, axis=1).max() for p in P)
    assert diameter(P) == pytest.approx(brute)


@pytest.mark.parametrize("dim", [2, 3])
def test_diameter_of_a_large_hull_is_within_its_bound(dim):
    """Beyond EXACT_DIAMETER_LIMIT hull vertices (every contact of a sphere is one) the diameter comes from
    the points extreme along sampled directions: never more, and at most 0.2 % less, than the true one."""
    from hapticli.gpis import model

    rng = np.random.default_rng(dim)
    for _ in range(5):
        P = rng.normal(size=(model.EXACT_DIAMETER_LIMIT + 1000, dim))
        P *= rng.uniform(0.5, 2.0, dim) / np.linalg.norm(P, axis=1, keepdims=True)  # all on an ellipsoid's hull
        brute = max(np.linalg.norm(P - p, axis=1).max() for p in P)
        assert 0.998 * brute <= diameter(P) <= brute


@pytest.mark.parametrize("dim", [2, 3])
def test_leave_one_out_residual_is_the_fit_without_that_contact(dim):
    """The closed form against its definition: refit without the contact (same frame, prior and kernel
    support) and evaluate there. The contact, pushed 5 mm into the sphere, is not an end of its diameter,
    so leaving it out does not change the kernel's support."""
    rng = np.random.default_rng(3)
    N = rng.normal(size=(40, dim))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    P = 0.075 * N
    k = int(np.argmin(np.abs(N[:, 0])))
    P[k] -= 0.005 * N[k]
    hyper = Hyper()
    frame, prior = model_frame(P, True, hyper)
    full = fit_in_frame(P, N, frame, hyper, prior)
    rest = np.delete(np.arange(len(P)), k)
    without = fit_in_frame(P[rest], N[rest], frame, hyper, prior)
    assert diameter(frame.to_model(P[rest])) == pytest.approx(diameter(frame.to_model(P)))
    expected = without(P[k : k + 1])[0]
    assert loo_value_residuals(full)[k] == pytest.approx(expected, rel=1e-6)
    assert loo_value_residuals(full, np.array([k, 0]))[0] == pytest.approx(expected, rel=1e-6)
    assert abs(expected) > 0.002  # the others put the surface millimetres from it
