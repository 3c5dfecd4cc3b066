"""The GPIS model: fit once to oriented contacts, evaluate many times (values, gradients, variance).

Shaped like scikit-learn's GaussianProcessRegressor: `fit(points, normals)` returns a model, and
`model(x, grad=True, var=True)` predicts. No I/O here. Coordinates are centred and scaled by the data's
diameter inside the model, so conditioning and the noise defaults do not depend on the object's size;
values come back in the input's units (with normals, f is about the signed distance near the surface).
"""

from __future__ import annotations

import contextlib
import logging
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import pdist
from threadpoolctl import threadpool_limits

from hapticli.errors import InputError, NumericalError
from hapticli.gpis import covariance
from hapticli.gpis.kernels import Kernel, Matern52, SquaredExponential, ThinPlate

log = logging.getLogger(__name__)

MIN_SAFE_MARGIN = 1.25  # below this the thin-plate covariance was indefinite in GPIS.md's measurements
CHUNK_ELEMENTS = 1 << 20  # test points x observations per evaluation block (8 MiB of float64)


def diameter(points: np.ndarray) -> float:
    """Largest pairwise distance, from the convex hull's vertices (exact, and cheap for many points)."""
    if len(points) > 64:
        with contextlib.suppress(QhullError):  # flat or degenerate sets: the full pairwise search is exact
            points = points[ConvexHull(points).vertices]
    return float(pdist(points).max()) if len(points) > 1 else 0.0


def make_kernel(name: str, R: float, length_scale: float) -> Kernel:
    """A kernel by name, in the model's normalised coordinates."""
    if name == "thin-plate":
        return ThinPlate(R)
    if name == "matern52":
        return Matern52(length_scale)
    if name == "squared-exponential":
        return SquaredExponential(length_scale)
    raise InputError(f"unknown kernel '{name}' (choose thin-plate, matern52, squared-exponential)")


@dataclass
class SpherePrior:
    """Prior mean (|x - c|^2 - rho^2) / (2 rho): negative inside a sphere, unit gradient on it.

    Decaying kernels (Matern, SE) revert to the prior mean away from the data; with a zero mean the
    zero level set would then appear everywhere far from the contacts.
    """

    centre: np.ndarray
    radius: float

    def value(self, x: np.ndarray) -> np.ndarray:
        d = x - self.centre
        return (np.einsum("ij,ij->i", d, d) - self.radius**2) / (2 * self.radius)

    def grad(self, x: np.ndarray) -> np.ndarray:
        return (x - self.centre) / self.radius


@dataclass
class GPISModel:
    """A fitted GPIS. Call it on (m, D) points: f, and optionally grad f (m, D) and var f (m,)."""

    kernel: Kernel
    centre: np.ndarray  # normalisation: x_n = (x - centre) / scale
    scale: float
    value_scale: float  # f = value_scale * f_n
    Xv: np.ndarray  # value observations (normalised)
    Xg: np.ndarray  # gradient observations (normalised)
    alpha: np.ndarray  # (K + Sigma)^-1 (y - prior)
    cho: tuple[np.ndarray, bool]  # Cholesky factor of K + Sigma, for the variance
    prior: SpherePrior | None
    with_normals: bool

    @property
    def dim(self) -> int:
        return self.Xv.shape[1]

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[1] != self.dim:
            raise InputError(f"query points have {x.shape[1]} coordinates, the model {self.dim}")
        xn = (x - self.centre) / self.scale
        out: list[np.ndarray] = [self.value_scale * self._mean(xn)]
        if grad:
            out.append((self.value_scale / self.scale) * self._blocks(xn, self._grad_chunk, self.dim))
        if var:
            out.append(self.value_scale**2 * self._blocks(xn, self._var_chunk, 1)[:, 0])
        return out[0] if len(out) == 1 else tuple(out)

    # --- evaluation (the hot path: every grid node goes through _mean) -----------------------------------

    def _mean(self, xn: np.ndarray) -> np.ndarray:
        """Posterior mean in chunks spread over threads; each chunk is a few BLAS products over r."""
        nv, ng, D = len(self.Xv), len(self.Xg), self.dim
        a_v = self.alpha[:nv]
        a_g = self.alpha[nv:].reshape(ng, D)
        c_g = np.einsum("ij,ij->i", self.Xg, a_g)  # x_j . a_j, so that (x - x_j) . a_j = x . a_j - c_j
        sq_v = np.einsum("ij,ij->i", self.Xv, self.Xv)
        sq_g = np.einsum("ij,ij->i", self.Xg, self.Xg)

        def distances(x: np.ndarray, X: np.ndarray, sq: np.ndarray) -> np.ndarray:
            r2 = np.einsum("ij,ij->i", x, x)[:, None] + sq[None, :] - 2.0 * (x @ X.T)
            return np.sqrt(np.maximum(r2, 0.0, out=r2), out=r2)

        def chunk(x: np.ndarray) -> np.ndarray:
            r = distances(x, self.Xv, sq_v)
            f = self.kernel.phi(r) @ a_v
            if ng:
                if self.Xg is not self.Xv:
                    r = distances(x, self.Xg, sq_g)
                g = x @ a_g.T
                g -= c_g
                g *= self.kernel.psi1(r)
                f -= g.sum(axis=1)
            if self.prior is not None:
                f += self.prior.value(x)
            return f

        return self._parallel(xn, chunk, max(nv, ng))

    def _grad_chunk(self, x: np.ndarray) -> np.ndarray:
        kx = covariance.prediction_cross(self.kernel, x, self.Xv, self.Xg, "grad")
        g = (kx @ self.alpha).reshape(len(x), self.dim)
        return g + self.prior.grad(x) if self.prior is not None else g

    def _var_chunk(self, x: np.ndarray) -> np.ndarray:
        kx = covariance.prediction_cross(self.kernel, x, self.Xv, self.Xg, "value")
        v = scipy.linalg.cho_solve(self.cho, kx.T)
        return np.maximum(self.kernel.variance - np.einsum("ij,ji->i", kx, v), 0.0)[:, None]

    def _blocks(self, xn: np.ndarray, fn, width: int) -> np.ndarray:
        per_point = (len(self.Xv) + len(self.Xg) * self.dim) * max(width, self.dim)
        rows = max(16, CHUNK_ELEMENTS // max(per_point, 1))
        return np.vstack([fn(xn[i : i + rows]) for i in range(0, len(xn), rows)]) if len(xn) else np.empty((0, width))

    @staticmethod
    def _parallel(xn: np.ndarray, chunk, n_obs: int) -> np.ndarray:
        rows = max(64, CHUNK_ELEMENTS // max(n_obs, 1))
        starts = range(0, len(xn), rows)
        if len(xn) <= rows:
            return chunk(xn)
        workers = min(os.cpu_count() or 1, len(starts))
        # numpy's elementwise work releases the GIL: one thread per core, one BLAS thread each.
        with threadpool_limits(1), ThreadPoolExecutor(workers) as pool:
            return np.concatenate(list(pool.map(lambda s: chunk(xn[s : s + rows]), starts)))


def _exterior_points(centre: np.ndarray, radius: float, dim: int, count: int) -> np.ndarray:
    """Evenly spread points on a sphere (Fibonacci) or circle around the data, for f = +1."""
    if dim == 2:
        a = 2 * np.pi * np.arange(count) / count
        return centre + radius * np.column_stack([np.cos(a), np.sin(a)])
    i = np.arange(count) + 0.5
    z = 1 - 2 * i / count
    phi = np.pi * (1 + 5**0.5) * i
    s = np.sqrt(1 - z * z)
    return centre + radius * np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def fit(
    points: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    kernel: str = "thin-plate",
    margin: float = 1.5,
    length_scale: float | None = None,
    value_noise: float = 1e-3,
    normal_noise: float = 0.05,
    interior: np.ndarray | None = None,
    exterior_count: int | None = None,
) -> GPISModel:
    """Fit a GPIS to contacts: with normals (gradient observations), or positions only (the baseline).

    points (N, D) and unit outward normals (N, D), D = 2 or 3. value_noise is in the input's units
    (about a position error), normal_noise is the std of each normal component. Without normals the
    baseline adds f = -1 at `interior` points (default: the centroid) and f = +1 on a sphere around the
    data, as Williams & Fitzgibbon do.
    """
    points = np.asarray(points, dtype=float)
    n, dim = points.shape
    if dim not in (2, 3):
        raise InputError(f"contacts must be 2-D or 3-D, got {dim} coordinates")
    if margin <= 1.0 and kernel == "thin-plate":
        raise InputError(f"--margin must exceed 1 for the thin-plate kernel, got {margin}")
    if kernel == "thin-plate" and margin < MIN_SAFE_MARGIN:
        log.warning("margin %.3g < %.2f: the thin-plate covariance may be indefinite", margin, MIN_SAFE_MARGIN)
    if value_noise <= 0 or normal_noise <= 0:
        raise InputError("value and normal noise must be positive")
    centre = points.mean(axis=0)
    size = diameter(points)
    if size <= 0:
        raise InputError("all contacts are at the same position")
    if normals is None:
        interior = np.atleast_2d(centre if interior is None else np.asarray(interior, dtype=float))
        if interior.shape[1] != dim:
            raise InputError(f"interior points need {dim} coordinates")
        radius = 1.5 * np.linalg.norm(points - centre, axis=1).max()
        exterior = _exterior_points(centre, radius, dim, exterior_count or (12 if dim == 2 else 20))
        Xv = np.vstack([points, interior, exterior])
        y = np.concatenate([np.zeros(n), -np.ones(len(interior)), np.ones(len(exterior))])
        scale, value_scale = diameter(Xv), 1.0
        Xv = (Xv - centre) / scale
        Xg = np.empty((0, dim))
        noise = np.full(len(Xv), (value_noise / size) ** 2)
    else:
        normals = np.asarray(normals, dtype=float)
        scale = value_scale = size
        Xv = Xg = (points - centre) / scale
        y = np.concatenate([np.zeros(n), normals.ravel()])
        noise = np.concatenate([np.full(n, (value_noise / scale) ** 2), np.full(n * dim, normal_noise**2)])
    R = margin * diameter(Xv)  # in normalised units: margin x the largest distance between observations
    ls = (length_scale / scale) if length_scale else 0.5 * diameter(Xv)
    k = make_kernel(kernel, R, ls)
    prior = None
    if kernel != "thin-plate":
        prior = SpherePrior(np.zeros(dim), float(np.linalg.norm(Xv[:n], axis=1).mean()))
        y = y - np.concatenate([prior.value(Xv), prior.grad(Xg).ravel()])
    K = covariance.joint(k, Xv, Xg)
    K[np.diag_indices_from(K)] += noise
    try:
        cho = scipy.linalg.cho_factor(K, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise NumericalError(
            f"the {k.name} covariance of {n} contacts is not positive definite"
            + (f" (R = {margin:g} x the largest distance): raise --margin" if kernel == "thin-plate" else "")
            + " or the noise"
        ) from None
    alpha = scipy.linalg.cho_solve(cho, y, check_finite=False)
    residual = np.linalg.norm(K @ alpha - y) / max(np.linalg.norm(y), 1e-300)
    if not np.isfinite(residual) or residual > 1e-6:
        raise NumericalError(f"the GPIS solve is inaccurate (relative residual {residual:.2g}): raise the noise")
    return GPISModel(k, centre, scale, value_scale, Xv, Xg, alpha, cho, prior, normals is not None)
