"""A GPIS that grows one observation block at a time: a block Cholesky update instead of a new fit.

An exploring planner refits after every ray. In a fixed frame and with a fixed kernel (both set from the
region explored, not from the data, so that nothing already factorised changes), appending k observations
to n costs the n x k cross-covariance, one triangular solve and a k x k factorisation:

    K = [[K11, K12], [K21, K22]],  L = [[L11, 0], [L21, L22]],  L21 = (L11^-1 K12)^T,
    L22 = chol(K22 - L21 L21^T)

instead of the O(n^3) factorisation. The prior mean may change at any time: it only enters the
right-hand side, so it costs one O(n^2) solve. Observations are function values (contacts: 0; free space:
a positive distance) and gradients (contact normals) at any points; they are kept in the order they came,
and every prediction maps the covariance blocks of covariance.py onto that order. No I/O here.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import scipy.linalg

from hapticli.errors import NumericalError
from hapticli.gpis import covariance
from hapticli.gpis.kernels import Kernel
from hapticli.gpis.model import CHUNK_ELEMENTS, Frame


class PriorMean(Protocol):
    """A prior mean of f and its gradient at normalised points (m, D), like SpherePrior."""

    def value(self, x: np.ndarray) -> np.ndarray: ...

    def grad(self, x: np.ndarray) -> np.ndarray: ...


def _cov(kernel: Kernel, Av: np.ndarray, Ag: np.ndarray, Bv: np.ndarray, Bg: np.ndarray) -> np.ndarray:
    """cov([f at Av; grad f at Ag], [f at Bv; grad f at Bg]), gradients point-major (normalised points)."""
    D = Av.shape[1]
    out = np.empty((len(Av) + D * len(Ag), len(Bv) + D * len(Bg)))
    nv, mv = len(Av), len(Bv)
    for rows, U, u in ((slice(0, nv), Av, "value"), (slice(nv, None), Ag, "grad")):
        for cols, V, v in ((slice(0, mv), Bv, "value"), (slice(mv, None), Bg, "grad")):
            if len(U) and len(V):
                out[rows, cols] = covariance.cross(kernel, U, V, u, v)  # type: ignore[arg-type]
    return out


class OnlineGPIS:
    """Values and gradients observed so far, the Cholesky factor of their covariance and the weights.

    Call it like a GPISModel on (m, D) points in input units: f, and optionally grad f (m, D), var f (m,).
    """

    def __init__(self, frame: Frame, kernel: Kernel, dim: int, prior: PriorMean | None = None) -> None:
        self.frame, self.kernel, self.dim, self.prior = frame, kernel, dim, prior
        self.Xv, self.Xg = np.empty((0, dim)), np.empty((0, dim))  # normalised points
        self.yv, self.yg = np.empty(0), np.empty(0)  # normalised observations (gradients point-major)
        self.pos_v, self.pos_g = np.empty(0, int), np.empty(0, int)  # where each sits in the factor
        self.factor = np.empty((0, 0))
        self.alpha = np.empty(0)

    @property
    def size(self) -> int:
        """How many scalar observations (a value or one gradient component each)."""
        return len(self.factor)

    def add(
        self,
        value_points: np.ndarray,
        values: np.ndarray,
        value_noise: np.ndarray | float,
        grad_points: np.ndarray | None = None,
        grads: np.ndarray | None = None,
        grad_noise: float = 0.0,
    ) -> None:
        """Append values (m,) at value_points (m, D) and gradients (k, D) at grad_points (k, D), all in input
        units, with their noise standard deviations (a value's in input units, a gradient component's)."""
        f = self.frame
        Bv = f.to_model(np.asarray(value_points, dtype=float).reshape(-1, self.dim))
        Bg = f.to_model(np.asarray(grad_points, dtype=float).reshape(-1, self.dim)) if grad_points is not None else None
        Bg = np.empty((0, self.dim)) if Bg is None else Bg
        yv = np.asarray(values, dtype=float).ravel() / f.value_scale
        yg = np.empty(0) if grads is None else np.asarray(grads, dtype=float).ravel() * (f.scale / f.value_scale)
        noise = np.concatenate(
            [
                np.broadcast_to((np.asarray(value_noise, dtype=float) / f.value_scale) ** 2, len(Bv)),
                np.full(len(yg), grad_noise**2),
            ]
        )
        n, k = self.size, len(noise)
        if k == 0:
            return
        K22 = _cov(self.kernel, Bv, Bg, Bv, Bg)
        K22[np.diag_indices_from(K22)] += noise
        old = np.concatenate([self.pos_v, self.pos_g])
        K12 = np.empty((n, k))
        K12[old] = _cov(self.kernel, self.Xv, self.Xg, Bv, Bg)
        L21 = scipy.linalg.solve_triangular(self.factor, K12, lower=True, check_finite=False).T
        try:
            L22 = scipy.linalg.cholesky(K22 - L21 @ L21.T, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            raise NumericalError("the exploration GPIS's covariance is not positive definite") from None
        factor = np.zeros((n + k, n + k))
        factor[:n, :n], factor[n:, :n], factor[n:, n:] = self.factor, L21, L22
        self.factor = factor
        self.pos_v = np.concatenate([self.pos_v, n + np.arange(len(Bv))])
        self.pos_g = np.concatenate([self.pos_g, n + len(Bv) + np.arange(len(yg))])
        self.Xv, self.Xg = np.vstack([self.Xv, Bv]), np.vstack([self.Xg, Bg])
        self.yv, self.yg = np.concatenate([self.yv, yv]), np.concatenate([self.yg, yg])
        self.set_prior(self.prior)

    def set_prior(self, prior: PriorMean | None) -> None:
        """A new prior mean (normalised coordinates): only the weights change."""
        self.prior = prior
        r = np.empty(self.size)
        r[self.pos_v], r[self.pos_g] = self.yv, self.yg
        if prior is not None:
            r[self.pos_v] -= prior.value(self.Xv)
            r[self.pos_g] -= prior.grad(self.Xg).ravel()
        self.alpha = scipy.linalg.cho_solve((self.factor, True), r, check_finite=False) if self.size else r

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        xn = self.frame.to_model(np.atleast_2d(np.asarray(x, dtype=float)))
        rows = max(16, CHUNK_ELEMENTS // max(self.size * self.dim, 1))
        parts = [self._predict(xn[i : i + rows], grad, var) for i in range(0, len(xn), rows)]
        f = np.concatenate([p[0] for p in parts]) if parts else np.empty(0)
        vs, scale = self.frame.value_scale, self.frame.scale
        out = [vs * f]
        if grad:
            out.append((vs / scale) * (np.vstack([p[1] for p in parts]) if parts else np.empty((0, self.dim))))
        if var:
            out.append(vs**2 * (np.concatenate([p[2] for p in parts]) if parts else np.empty(0)))
        return out[0] if len(out) == 1 else tuple(out)

    def _cross(self, xn: np.ndarray, kind: str) -> np.ndarray:
        """cov(f or grad f at xn, every observation), columns in the factor's order."""
        kx = np.empty((len(xn) * (self.dim if kind == "grad" else 1), self.size))
        kx[:, np.concatenate([self.pos_v, self.pos_g])] = covariance.prediction_cross(
            self.kernel,
            xn,
            self.Xv,
            self.Xg,
            kind,  # type: ignore[arg-type]
        )
        return kx

    def _predict(self, xn: np.ndarray, grad: bool, var: bool) -> tuple[np.ndarray, ...]:
        prior = self.prior
        f = np.zeros(len(xn)) if prior is None else prior.value(xn)
        g = (np.zeros((len(xn), self.dim)) if prior is None else prior.grad(xn)) if grad else None
        v = np.full(len(xn), self.kernel.variance) if var else None
        if not self.size:
            return f, g, v
        kx = self._cross(xn, "value")
        f = f + kx @ self.alpha
        if grad:
            g = g + (self._cross(xn, "grad") @ self.alpha).reshape(len(xn), self.dim)
        if var:
            w = scipy.linalg.solve_triangular(self.factor, kx.T, lower=True, check_finite=False)
            v = np.maximum(self.kernel.variance - np.einsum("ij,ij->j", w, w), 0.0)
        return f, g, v
