"""Noise levels from the data: the log marginal likelihood of the contacts, maximised (issue 14).

The posterior mean depends on the kernel and the noise only through the ratios lambda = noise variance /
signal variance, so the signal variance s^2 is profiled out in closed form (s^2 = y^T A^-1 y / m with
A = K0 + diag(lambda)) and two parameters remain (the model, whose kernel carries no s^2, is then fitted
with noise variances lambda: the same posterior mean; the report gives the noise in physical units,
s^2 lambda), log lambda_value and log lambda_normal, fitted by
L-BFGS with the exact gradient (one Cholesky factor and its inverse's diagonal per step). For speed at
large N the likelihood uses a subsample of the contacts (the noise is a property of each contact, so a
random subset estimates it as well).

Guards against the degenerate optimum GPyTorch fell into on sparse sets (a flat field: the normals
explained as noise): the learned standard deviations are clipped to physical ranges (value noise at most
MAX_VALUE_NOISE of the size, normal noise at most MAX_NORMAL_NOISE), and a failed or non-finite
optimisation falls back to the fixed values; both are reported.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
from threadpoolctl import threadpool_limits

from hapticli.gpis import covariance
from hapticli.gpis.hyper import Hyper
from hapticli.gpis.model import diameter, make_kernel, model_frame

log = logging.getLogger(__name__)

SUBSET = 100  # contacts in the likelihood: a 400 x 400 factor per step
MIN_VALUE_NOISE, MAX_VALUE_NOISE = 1e-5, 0.05  # fractions of the contacts' diameter
MIN_NORMAL_NOISE, MAX_NORMAL_NOISE = 1e-3, 0.3  # per normal component
JITTER = 1e-10  # lower bound of every lambda: keeps A positive definite


@dataclass(frozen=True)
class NoiseSelection:
    """What `select_noise` chose and why: the noise the data show (std, input units), the values the
    model is fitted with (the same ratios to the unit-amplitude kernel), and how it got there."""

    value_noise: float  # std of contact positions
    normal_noise: float  # std of each normal component
    fit_value_noise: float  # Hyper.value_noise of the fit
    fit_normal_noise: float
    log_likelihood: float  # per observation, of the chosen values on the subsample
    contacts: int  # used in the likelihood
    note: str  # "", or what the guard did

    def as_dict(self) -> dict[str, float | int | str]:
        return dataclasses.asdict(self)


def _profile(params: np.ndarray, K0: np.ndarray, y: np.ndarray, nv: int) -> tuple[float, np.ndarray]:
    """Negative profiled log likelihood per observation and its gradient in (log lambda_v, log lambda_n)."""
    lam = np.exp(params) + JITTER
    A = K0.copy()
    diag = np.concatenate([np.full(nv, lam[0]), np.full(len(y) - nv, lam[1])])
    A[np.diag_indices_from(A)] += diag
    try:
        L = scipy.linalg.cholesky(A, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return np.inf, np.zeros(2)
    alpha = scipy.linalg.cho_solve((L, True), y, check_finite=False)
    m = len(y)
    quad = float(y @ alpha)
    value = 0.5 * m * np.log(quad / m) + float(np.log(np.diag(L)).sum())
    inverse, _ = scipy.linalg.lapack.dpotri(L, lower=1)
    inv_diag = np.diag(inverse)
    grad = np.empty(2)
    for k, part in enumerate((slice(0, nv), slice(nv, m))):
        grad[k] = (lam[k] - JITTER) * (0.5 * inv_diag[part].sum() - 0.5 * m * (alpha[part] ** 2).sum() / quad)
    return value / m, grad / m


def select_noise(points: np.ndarray, normals: np.ndarray, hyper: Hyper, seed: int = 0) -> NoiseSelection:
    """Value and normal noise that maximise the marginal likelihood of the contacts (with normals)."""
    n = len(points)
    if n > SUBSET:
        points, normals = (a[np.random.default_rng(seed).choice(n, SUBSET, replace=False)] for a in (points, normals))
    frame, prior = model_frame(points, True, hyper)
    x = frame.to_model(points)
    y = np.concatenate([np.zeros(len(x)), normals.ravel()])
    if prior is not None:
        y = y - np.concatenate([prior.value(x), prior.grad(x).ravel()])
    extent = diameter(x)
    ls = hyper.length_scale / frame.scale if hyper.length_scale else 0.5 * extent
    K0 = covariance.joint(make_kernel(hyper.kernel, hyper.margin * extent, ls), x, x)
    start = np.log([(hyper.value_noise / frame.value_scale) ** 2, hyper.normal_noise**2]) - np.log(K0[0, 0])
    # one BLAS thread: for matrices this small, threads only wait for each other (30x slower on a busy machine)
    with threadpool_limits(1):
        result = scipy.optimize.minimize(_profile, start, args=(K0, y, len(x)), jac=True, method="L-BFGS-B")
    if not (result.success or result.status == 2) or not np.isfinite(result.fun):
        v, g = hyper.value_noise, hyper.normal_noise
        return NoiseSelection(v, g, v, g, float("nan"), len(x), "optimiser failed: the fixed values")
    lam = np.exp(result.x) + JITTER
    with threadpool_limits(1):
        s2 = _signal_variance(K0, y, lam, len(x))
    value, normal = np.sqrt(s2 * lam)  # normalised std
    clipped = np.clip([value, normal], [MIN_VALUE_NOISE, MIN_NORMAL_NOISE], [MAX_VALUE_NOISE, MAX_NORMAL_NOISE])
    note = "clipped to the guard's range" if (clipped != [value, normal]).any() else ""
    fit_value, fit_normal = clipped / np.sqrt(s2)
    return NoiseSelection(
        float(clipped[0] * frame.value_scale),
        float(clipped[1]),
        float(fit_value * frame.value_scale),
        float(fit_normal),
        -float(result.fun),
        len(x),
        note,
    )


def _signal_variance(K0: np.ndarray, y: np.ndarray, lam: np.ndarray, nv: int) -> float:
    """The profiled signal variance s^2 = y^T A^-1 y / m at these lambdas."""
    A = K0.copy()
    A[np.diag_indices_from(A)] += np.concatenate([np.full(nv, lam[0]), np.full(len(y) - nv, lam[1])])
    return float(y @ scipy.linalg.solve(A, y, assume_a="pos") / len(y))


def with_selected_noise(points: np.ndarray, normals: np.ndarray, hyper: Hyper) -> tuple[Hyper, NoiseSelection]:
    """`hyper` with the value and normal noise learned from the contacts, and the selection's report."""
    chosen = select_noise(points, normals, hyper)
    if chosen.note:
        log.info("noise selection: %s", chosen.note)
    return dataclasses.replace(hyper, value_noise=chosen.fit_value_noise, normal_noise=chosen.fit_normal_noise), chosen
