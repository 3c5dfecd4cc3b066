"""The GPIS model: fit once to oriented contacts, evaluate many times (values, gradients, variance).

Shaped like scikit-learn's GaussianProcessRegressor: `fit(points, normals)` returns a model, and
`model(x, grad=True, var=True)` predicts. No I/O here. Coordinates are centred and scaled by the data's
diameter inside the model (a `Frame`), so conditioning and the noise defaults do not depend on the
object's size; values come back in the input's units (with normals, f is about the signed distance).
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import psutil
import scipy.linalg
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import pdist
from threadpoolctl import threadpool_limits

from hapticli.errors import InputError, NumericalError
from hapticli.gpis import covariance
from hapticli.gpis.hyper import KERNELS, Hyper
from hapticli.gpis.kernels import Kernel, Matern52, SquaredExponential, ThinPlate

log = logging.getLogger(__name__)

CHUNK_ELEMENTS = 1 << 20  # test points x observations per evaluation block (8 MiB of float64)
MIN_RCOND = 1e-14  # a reciprocal condition number below this makes the solve meaningless
# Above this order the bundled OpenBLAS's multi-threaded SkylakeX kernels segfaulted here (a 20000 x 20000
# potrf, and even a GEMM with that output); one BLAS thread, or OPENBLAS_CORETYPE=Haswell, ran it fine.
THREADED_BLAS_LIMIT = 16000
EXACT_DIAMETER_LIMIT = 2048  # hull vertices whose pairwise distances diameter() computes all of
HULL_FROM = 256  # below this many points all pairwise distances are cheaper than the hull (each local expert)
DIAMETER_DIRECTIONS = 1000


def diameter(points: np.ndarray) -> float:
    """Largest pairwise distance, from the convex hull's vertices: exact up to EXACT_DIAMETER_LIMIT of them,
    beyond within 0.2 % (see _extreme_points; a sphere's 10^4 contacts are all on its hull, and their
    5 x 10^7 pairwise distances took 1 s)."""
    if len(points) > HULL_FROM:
        with contextlib.suppress(QhullError):  # flat or degenerate sets: the full pairwise search is exact
            points = points[ConvexHull(points).vertices]
    if len(points) > EXACT_DIAMETER_LIMIT:
        points = _extreme_points(points)
    return float(pdist(points).max()) if len(points) > 1 else 0.0


def _extreme_points(points: np.ndarray) -> np.ndarray:
    """The points (N, D) that are extreme along DIAMETER_DIRECTIONS directions spread over a half circle or
    half sphere. Both ends of a diametral pair are extreme along the pair's own direction; along the nearest
    sampled direction, at angle t from it, the extreme pair is at least cos(t) x the diameter apart, and t is
    under 0.06 rad here (cos > 0.998)."""
    k, dim = DIAMETER_DIRECTIONS, points.shape[1]
    if dim == 2:
        angle = np.pi * np.arange(k) / k
        directions = np.column_stack([np.cos(angle), np.sin(angle)])
    else:  # a Fibonacci lattice on the upper half sphere
        z = (np.arange(k) + 0.5) / k
        phi = np.pi * (3.0 - np.sqrt(5.0)) * np.arange(k)
        r = np.sqrt(1.0 - z * z)
        directions = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    ends = []
    for chunk in np.array_split(directions, max(1, k * len(points) // CHUNK_ELEMENTS)):
        along = chunk @ points.T  # (directions, N): argmax along rows, 3x faster than down (N, directions)
        ends += [along.argmax(axis=1), along.argmin(axis=1)]
    return points[np.unique(np.concatenate(ends))]


def make_kernel(name: str, R: float, length_scale: float) -> Kernel:
    """A kernel by name, in the model's normalised coordinates."""
    if name == "thin-plate":
        return ThinPlate(R)
    if name == "matern52":
        return Matern52(length_scale)
    if name == "squared-exponential":
        return SquaredExponential(length_scale)
    raise InputError.naming(f"{{kernel}}: unknown value {name!r} (choose {', '.join(KERNELS)})")


@dataclass(frozen=True)
class Frame:
    """Normalised coordinates x_n = (x - centre) / scale; f = value_scale * f_n."""

    centre: np.ndarray
    scale: float
    value_scale: float

    def to_model(self, x: np.ndarray) -> np.ndarray:
        return (x - self.centre) / self.scale


@dataclass(frozen=True)
class SpherePrior:
    """Prior mean (|x - c|^2 - rho^2) / (2 rho): negative inside a sphere, unit gradient on it.

    Sparse touch leaves large gaps between contacts; there the posterior reverts to its prior mean. A
    sphere through the contacts (Dragiev et al. 2011; yannickstorm/SurfaceConstruction's shape priors)
    is a far better guess for a compact object than zero, and decaying kernels (Matern, SE) need it,
    or the zero level would appear everywhere far from the data. Measured on 15 contacts: about half
    the Chamfer error of a zero mean with the thin-plate kernel (docs/accuracy.md).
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
    frame: Frame
    Xv: np.ndarray  # value observations (normalised)
    Xg: np.ndarray  # gradient observations (normalised)
    alpha: np.ndarray  # (K + Sigma)^-1 (y - prior)
    factor: np.ndarray  # lower Cholesky factor of K + Sigma, for the variance
    prior: SpherePrior | None

    @property
    def dim(self) -> int:
        return self.Xv.shape[1]

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.shape[1] != self.dim:
            raise InputError(f"query points have {x.shape[1]} coordinates, the model {self.dim}")
        f, g, v = self.predict_normalised(self.frame.to_model(x), grad, var, threads=True)
        vs = self.frame.value_scale
        out = [vs * f] + ([(vs / self.frame.scale) * g] if grad else []) + ([vs**2 * v] if var else [])
        return out[0] if len(out) == 1 else tuple(out)

    def predict_normalised(
        self, xn: np.ndarray, grad: bool, var: bool, threads: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """f_n, its gradient and variance at normalised points (threads=False inside other workers)."""
        width = max(len(self.Xv), len(self.Xg))
        f = parallel_rows(xn, self.mean_normalised, width) if threads else self.mean_normalised(xn)
        g = self._blocks(xn, self._grad_chunk, self.dim) if grad else None
        v = self._blocks(xn, self._var_chunk, 1)[:, 0] if var else None
        return f, g, v

    # --- evaluation (the hot path: every grid node goes through mean_normalised) -------------------------

    def mean_normalised(self, x: np.ndarray) -> np.ndarray:
        """Posterior mean at normalised points: distances by one BLAS product, then two reductions.

        f(x) = sum_j phi(r_j) a_j - sum_j psi1(r_j) (x - x_j) . b_j, with (x - x_j) . b_j = x . b_j - c_j.
        """
        nv, D = len(self.Xv), self.dim
        a_v, a_g = self.alpha[:nv], self.alpha[nv:].reshape(-1, D)
        if isinstance(self.kernel, ThinPlate) and self.Xg is self.Xv:
            f = self._thin_plate_mean(x, _squared_distances(x, self.Xv), a_v, a_g)
        else:
            r = _distances(x, self.Xv)
            f = self.kernel.phi(r) @ a_v
            if len(self.Xg):
                if self.Xg is not self.Xv:
                    r = _distances(x, self.Xg)
                g = x @ a_g.T
                g -= np.einsum("ij,ij->i", self.Xg, a_g)
                g *= self.kernel.psi1(r)
                f -= g.sum(axis=1)
        if self.prior is not None:
            f += self.prior.value(x)
        return f

    def _thin_plate_mean(self, x: np.ndarray, r2: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The same sum with phi = 2r^3 - 3Rr^2 + R^3 and psi1 = 6(r - R) expanded, so that only r and r^3
        (r^2 r, in r2's memory) are formed per (node, contact) pair; every other term is a BLAS product or O(1)
        per node:

            f = 2 (r^3 a) - 3R sum_j a_j r_j^2 + R^3 sum a - 6 [x . (r B) - r c] + 6R (x . sum B - sum c)
            sum_j a_j r_j^2 = |x|^2 sum a - 2 x . (X^T a) + sum_j a_j |x_j|^2
        """
        R, X = self.kernel.R, self.Xv
        c = np.einsum("ij,ij->i", X, b)
        r = np.sqrt(r2)
        rb = r @ np.column_stack([b, c])  # (m, D + 1)
        xx = np.einsum("ij,ij->i", x, x)
        quad = xx * a.sum() - 2.0 * (x @ (X.T @ a)) + a @ np.einsum("ij,ij->i", X, X)
        r2 *= r
        f = 2.0 * (r2 @ a) - 3.0 * R * quad + R**3 * a.sum()
        f -= 6.0 * (np.einsum("ij,ij->i", x, rb[:, :-1]) - rb[:, -1])
        f += 6.0 * R * (x @ b.sum(axis=0) - c.sum())
        return f

    def _grad_chunk(self, x: np.ndarray) -> np.ndarray:
        kx = covariance.prediction_cross(self.kernel, x, self.Xv, self.Xg, "grad")
        g = (kx @ self.alpha).reshape(len(x), self.dim)
        return g + self.prior.grad(x) if self.prior is not None else g

    def _var_chunk(self, x: np.ndarray) -> np.ndarray:
        kx = covariance.prediction_cross(self.kernel, x, self.Xv, self.Xg, "value")
        w = scipy.linalg.solve_triangular(self.factor, kx.T, lower=True, check_finite=False)
        return np.maximum(self.kernel.variance - np.einsum("ij,ij->j", w, w), 0.0)[:, None]

    def _blocks(self, xn: np.ndarray, fn: Callable[[np.ndarray], np.ndarray], width: int) -> np.ndarray:
        rows = max(16, CHUNK_ELEMENTS // max(len(self.alpha) * max(width, self.dim), 1))
        if not len(xn):
            return np.empty((0, width))
        return np.vstack([fn(xn[i : i + rows]) for i in range(0, len(xn), rows)])


def loo_value_residuals(model: GPISModel, contacts: np.ndarray | None = None) -> np.ndarray:
    """Leave-one-contact-out residual of f at each of `contacts` (default: all; input units): f predicted
    there by all the other contacts (values and normals), minus its observed 0 -- about how far the rest of
    the data puts the surface from it. Closed form (Rasmussen & Williams 5.4.2, in blocks of a value and its
    gradient): r_b = (K^-1)_bb^-1 alpha_b, with (K^-1)_bb = C_b^T C_b from the columns C_b of L^-1 at contact
    b's rows. Only those blocks are formed, not K^-1: its other entries are never needed, and building it
    (dpotri, which holds the GIL) cost local experts more than their fit. Needs a fit with normals."""
    n, D = model.Xv.shape
    b = np.arange(n) if contacts is None else np.asarray(contacts)
    index = np.column_stack([b, n + D * b[:, None] + np.arange(D)])  # (c, D + 1) rows of each contact
    inverse, at = _inverse_columns(model.factor, index)
    step = max(1, CHUNK_ELEMENTS // ((D + 1) * len(inverse)))  # contacts whose columns fit in one chunk
    r = np.empty(len(b))
    for s in range(0, len(b), step):
        columns = inverse[:, at[s : s + step]].transpose(1, 2, 0)  # (c, D + 1, rows)
        blocks = columns @ columns.transpose(0, 2, 1)  # (c, D + 1, D + 1)
        r[s : s + step] = np.linalg.solve(blocks, model.alpha[index[s : s + step]][:, :, None])[:, 0, 0]
    return -model.frame.value_scale * r


def _inverse_columns(factor: np.ndarray, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns of L^-1 (L: the lower Cholesky factor) at `index` (c, D + 1) from the first row any can be non-zero
    in, and where they are in the array returned: for at most 2/3 of its columns by solves on the trailing blocks where
    the value and the gradient columns start (a local expert's leaf is last: a third of the flops), else by dtrtri."""
    if 3 * index.size <= 2 * len(factor):
        top, at = int(index.min()), np.arange(index.size).reshape(index.shape, order="F")
        columns = np.zeros((len(factor) - top, index.size), order="F")
        for part in (slice(0, 1), slice(1, None)):  # the value rows, then the gradient rows
            rows, s = index[:, part].T.ravel(), int(index[:, part].min())
            rhs = (np.arange(s, len(factor))[:, None] == rows).astype(float, order="F")  # identity columns
            columns[s - top :, at[:, part].T.ravel()] = scipy.linalg.blas.dtrsm(1.0, factor[s:, s:], rhs, lower=1)
        return columns, at
    inverse, info = scipy.linalg.lapack.dtrtri(factor, lower=1)
    if info != 0:
        raise NumericalError("the GPIS covariance cannot be inverted for the outlier test")
    return inverse, index


def _squared_distances(x: np.ndarray, X: np.ndarray) -> np.ndarray:
    """|x_i - X_j|^2 (m, n) by one BLAS product and two in-place sums (-2 X is exact), clipped at 0."""
    r2 = x @ (-2.0 * X).T
    r2 += np.einsum("ij,ij->i", x, x)[:, None]
    r2 += np.einsum("ij,ij->i", X, X)[None, :]
    return np.maximum(r2, 0.0, out=r2)


def _distances(x: np.ndarray, X: np.ndarray) -> np.ndarray:
    r2 = _squared_distances(x, X)
    return np.sqrt(r2, out=r2)


def parallel_rows(x: np.ndarray, fn: Callable[[np.ndarray], np.ndarray], width: int) -> np.ndarray:
    """fn over row chunks of x on every core; numpy's elementwise work releases the GIL."""
    rows = max(64, CHUNK_ELEMENTS // max(width, 1))
    if len(x) <= rows:
        return fn(x)
    starts = range(0, len(x), rows)
    with threadpool_limits(1), ThreadPoolExecutor(min(os.cpu_count() or 1, len(starts))) as pool:
        return np.concatenate(list(pool.map(lambda s: fn(x[s : s + rows]), starts)))


def _exterior_points(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Points for f = +1 around the data: corners, edge and face midpoints of its grown bounding box.

    A box is shape-neutral (a sphere of exterior points would hand the baseline a spherical prior);
    epfl-lasa/GPIS similarly scatters about 20 points outside the data.
    """
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    grid = np.array(np.meshgrid(*[(-1.0, 0.0, 1.0)] * len(lo), indexing="ij")).reshape(len(lo), -1).T
    return centre + grid[np.abs(grid).sum(axis=1) > 0] * half


def dense_bytes(n_contacts: int, dim: int, with_normals: bool) -> int:
    """Memory the dense fit needs for n contacts (the covariance, a block temporary, the solve)."""
    return covariance.joint_bytes(n_contacts, n_contacts if with_normals else 0, dim)


def check_memory(n_contacts: int, dim: int, with_normals: bool) -> None:
    """Refuse a dense fit that would not fit in the available memory, before allocating anything."""
    need, have = dense_bytes(n_contacts, dim, with_normals), psutil.virtual_memory().available
    if need > 0.8 * have:
        raise InputError.naming(
            f"a dense GPIS of {n_contacts} contacts needs about {need / 2**30:.1f} GiB, "
            f"{have / 2**30:.1f} GiB are available: use {{method}} 'local'"
        )


def fit_in_frame(
    points: np.ndarray,
    normals: np.ndarray | None,
    frame: Frame,
    hyper: Hyper,
    prior: SpherePrior | None,
    interior: np.ndarray | None = None,
) -> GPISModel:
    """The dense fit in a given frame (points in the input's units); local experts share one frame."""
    n, dim = points.shape
    xn = frame.to_model(points)
    if normals is None:
        lo, hi = xn.min(axis=0), xn.max(axis=0)
        grow = 0.5 * (hi - lo).max()
        inner = frame.to_model(np.atleast_2d(points.mean(axis=0) if interior is None else interior))
        Xv = np.vstack([xn, inner, _exterior_points(lo - grow, hi + grow)])
        y = np.concatenate([np.zeros(n), -np.ones(len(inner)), np.ones(len(Xv) - n - len(inner))])
        Xg = np.empty((0, dim))
        noise = np.full(len(Xv), (hyper.value_noise / frame.scale) ** 2)
    else:
        Xv = Xg = xn
        y = np.concatenate([np.zeros(n), normals.ravel()])
        noise = np.concatenate(
            [np.full(n, (hyper.value_noise / frame.value_scale) ** 2), np.full(n * dim, hyper.normal_noise**2)]
        )
    extent = diameter(Xv)
    ls = hyper.length_scale / frame.scale if hyper.length_scale else 0.5 * extent
    kernel = make_kernel(hyper.kernel, hyper.margin * extent, ls)
    if prior is not None:
        y = y - np.concatenate([prior.value(Xv), prior.grad(Xg).ravel()])
    K = covariance.joint(kernel, Xv, Xg)
    K[np.diag_indices_from(K)] += noise
    anorm = float(np.abs(K).sum(axis=0).max())
    # K is symmetric, so its transpose is the same matrix in Fortran order: LAPACK factorises it in place
    # entering threadpool_limits scans the process's libraries (milliseconds): only where it is needed,
    # not for each of a local fit's hundreds of small experts
    with threadpool_limits(1) if len(K) > THREADED_BLAS_LIMIT else contextlib.nullcontext():
        factor, info = scipy.linalg.lapack.dpotrf(K.T, lower=1, overwrite_a=1, clean=1)
    if info != 0:
        hint = (
            f" (R = {hyper.margin:g} x the largest distance): raise {{margin}} or"
            if hyper.kernel == "thin-plate"
            else ""
        )
        raise NumericalError.naming(
            f"the {kernel.name} covariance of {n} contacts is not positive definite{hint} raise {{value_noise}} "
            "and {normal_noise}"
        )
    rcond, _ = scipy.linalg.lapack.dpocon(factor, anorm, uplo="L")
    if not rcond > MIN_RCOND:
        raise NumericalError.naming(
            f"the GPIS covariance is too ill-conditioned (rcond {rcond:.1e}): "
            "raise {value_noise} and {normal_noise}"
        )
    alpha = scipy.linalg.cho_solve((factor, True), y, check_finite=False)
    return GPISModel(kernel, frame, Xv, Xg, alpha, factor, prior)


def model_frame(points: np.ndarray, with_normals: bool, hyper: Hyper) -> tuple[Frame, SpherePrior | None]:
    """The normalisation and prior mean for these contacts (shared by the dense and local fits)."""
    size = diameter(points)
    if size <= 0:
        raise InputError("all contacts are at the same position")
    centre = points.mean(axis=0)
    # with normals f is a distance (value_scale = size); the baseline's f = -1/0/+1 levels are unitless
    frame = Frame(centre, size, size if with_normals else 1.0)
    prior = None
    if hyper.prior == "sphere" or hyper.kernel != "thin-plate":
        prior = SpherePrior(np.zeros(points.shape[1]), float(np.linalg.norm(frame.to_model(points), axis=1).mean()))
    return frame, prior


def fit(
    points: np.ndarray,
    normals: np.ndarray | None = None,
    *,
    interior: np.ndarray | None = None,
    **hyper: object,
) -> GPISModel:
    """Fit a GPIS to contacts: with normals (gradient observations), or positions only (the baseline).

    points (N, D) and unit outward normals (N, D), D = 2 or 3; keyword hyper-parameters as in `Hyper`
    (kernel, margin, length_scale, value_noise, normal_noise, prior). Without normals the baseline adds
    f = -1 at `interior` points (default: the centroid) and f = +1 around the data, as Williams &
    Fitzgibbon do.
    """
    points = np.asarray(points, dtype=float)
    n, dim = points.shape
    if dim not in (2, 3):
        raise InputError(f"contacts must be 2-D or 3-D, got {dim} coordinates")
    h = Hyper(**hyper)  # type: ignore[arg-type]
    h.check()
    if interior is not None and np.atleast_2d(interior).shape[1] != dim:
        raise InputError(f"interior points need {dim} coordinates")
    check_memory(n, dim, normals is not None)
    frame, prior = model_frame(points, normals is not None, h)
    return fit_in_frame(points, None if normals is None else np.asarray(normals, float), frame, h, prior, interior)
