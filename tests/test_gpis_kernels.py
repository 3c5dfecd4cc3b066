"""Every covariance block against finite differences of the kernel, in 2-D and 3-D."""

import numpy as np
import pytest

from hapticli.gpis.covariance import cross, joint
from hapticli.gpis.kernels import Matern52, SquaredExponential, ThinPlate

KERNELS = [ThinPlate(3.0), Matern52(0.7), SquaredExponential(0.6)]
EPS = 1e-5


def _phi(kernel, u, v):
    return kernel.phi(np.linalg.norm(u - v))


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
@pytest.mark.parametrize("dim", [2, 3])
def test_blocks_match_finite_differences(kernel, dim):
    rng = np.random.default_rng(dim)
    U, V = rng.normal(size=(4, dim)), rng.normal(size=(5, dim))
    unit = np.eye(dim)
    gv = cross(kernel, U, V, "grad", "value").reshape(4, dim, 5)
    vg = cross(kernel, U, V, "value", "grad").reshape(4, 5, dim)
    gg = cross(kernel, U, V, "grad", "grad").reshape(4, dim, 5, dim)
    for i, u in enumerate(U):
        for j, v in enumerate(V):
            for a in range(dim):
                du = (_phi(kernel, u + EPS * unit[a], v) - _phi(kernel, u - EPS * unit[a], v)) / (2 * EPS)
                dv = (_phi(kernel, u, v + EPS * unit[a]) - _phi(kernel, u, v - EPS * unit[a])) / (2 * EPS)
                assert gv[i, a, j] == pytest.approx(du, rel=1e-5, abs=1e-7)
                assert vg[i, j, a] == pytest.approx(dv, rel=1e-5, abs=1e-7)
                for b in range(dim):
                    e, f = EPS * unit[a], EPS * unit[b]
                    mixed = (
                        _phi(kernel, u + e, v + f)
                        - _phi(kernel, u + e, v - f)
                        - _phi(kernel, u - e, v + f)
                        + _phi(kernel, u - e, v - f)
                    ) / (4 * EPS * EPS)
                    assert gg[i, a, j, b] == pytest.approx(mixed, rel=1e-4, abs=1e-5)


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
def test_gradient_block_at_zero_distance_is_the_limit(kernel):
    """At r = 0 the gradient-gradient block must be the limit -psi1(0) I (thin plate: 6 R I), not NaN."""
    x = np.zeros((1, 3))
    block = cross(kernel, x, x, "grad", "grad")
    near = cross(kernel, x, x + 1e-7, "grad", "grad")
    assert np.isfinite(block).all()
    np.testing.assert_allclose(block, near, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(block, -kernel.psi1(np.zeros(1))[0] * np.eye(3))


def test_thin_plate_matches_the_corrected_formulas():
    """GPIS.md: k = 2r^3 - 3Rr^2 + R^3, dk/du = 6 d (r - R), d2k/du dv = 6[(R - r) I - d d^T / r]."""
    R = 2.5
    u, v = np.array([[0.3, -0.2, 0.5]]), np.array([[-0.1, 0.4, 0.2]])
    d = (u - v)[0]
    r = np.linalg.norm(d)
    k = ThinPlate(R)
    assert cross(k, u, v, "value", "value")[0, 0] == pytest.approx(2 * r**3 - 3 * R * r**2 + R**3)
    np.testing.assert_allclose(cross(k, u, v, "grad", "value")[:, 0], 6 * d * (r - R))
    np.testing.assert_allclose(cross(k, u, v, "grad", "grad"), 6 * ((R - r) * np.eye(3) - np.outer(d, d) / r))


def test_thin_plate_needs_a_margin_on_R():
    """With R equal to the largest distance the joint covariance is indefinite; 1.5x is positive definite."""
    rng = np.random.default_rng(7)
    P = rng.normal(size=(50, 3))
    P /= np.linalg.norm(P, axis=1, keepdims=True)
    dmax = max(np.linalg.norm(p - q) for p in P for q in P)
    assert np.linalg.eigvalsh(joint(ThinPlate(dmax), P, P)).min() < 0
    assert np.linalg.eigvalsh(joint(ThinPlate(1.5 * dmax), P, P)).min() > 0


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda k: k.name)
@pytest.mark.parametrize("same", [True, False])
def test_joint_matrix_is_the_blocks_of_cross(kernel, same):
    """The strided in-place assembly equals the block matrix of the reference `cross` blocks."""
    rng = np.random.default_rng(11)
    Xv = rng.normal(size=(6, 3))
    Xg = Xv if same else rng.normal(size=(4, 3))
    blocks = np.block(
        [
            [cross(kernel, Xv, Xv, "value", "value"), cross(kernel, Xv, Xg, "value", "grad")],
            [cross(kernel, Xg, Xv, "grad", "value"), cross(kernel, Xg, Xg, "grad", "grad")],
        ]
    )
    np.testing.assert_allclose(joint(kernel, Xv, Xg), blocks, rtol=1e-12, atol=1e-12)
