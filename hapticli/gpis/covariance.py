"""Covariance blocks between function values and gradients, for any radial kernel in any dimension.

Observations are ordered as [values at Xv (nv); gradients at Xg, point-major (ng * D)]. The same
`cross` builds the training matrix, the test cross-covariance and the gradient of the prediction, so the
block formulas exist once (see kernels.py for their derivation).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hapticli.gpis.kernels import Kernel

Kind = Literal["value", "grad"]


def pairwise(U: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Differences d = u - v (nu, nv, D) and distances r (nu, nv)."""
    d = U[:, None, :] - V[None, :, :]
    return d, np.sqrt(np.einsum("ijk,ijk->ij", d, d))


def cross(kernel: Kernel, U: np.ndarray, V: np.ndarray, u: Kind, v: Kind) -> np.ndarray:
    """cov(obs_u at U, obs_v at V) as a 2-D matrix; gradient rows/columns are point-major (i*D + a)."""
    d, r = pairwise(U, V)
    nu, nv, D = d.shape
    if u == "value" and v == "value":
        return kernel.phi(r)
    psi1 = kernel.psi1(r)
    if u == "grad" and v == "value":
        return (psi1[..., None] * d).transpose(0, 2, 1).reshape(nu * D, nv)
    if u == "value" and v == "grad":
        return (-psi1[..., None] * d).reshape(nu, nv * D)
    psi2 = kernel.psi2(r)
    block = -(psi1[..., None, None] * np.eye(D) + psi2[..., None, None] * d[..., :, None] * d[..., None, :])
    return block.transpose(0, 2, 1, 3).reshape(nu * D, nv * D)


def joint(kernel: Kernel, Xv: np.ndarray, Xg: np.ndarray) -> np.ndarray:
    """The prior covariance of all observations: values at Xv and gradients at Xg."""
    Kvv = cross(kernel, Xv, Xv, "value", "value")
    if len(Xg) == 0:
        return Kvv
    Kvg = cross(kernel, Xv, Xg, "value", "grad")
    Kgg = cross(kernel, Xg, Xg, "grad", "grad")
    return np.block([[Kvv, Kvg], [Kvg.T, Kgg]])


def prediction_cross(kernel: Kernel, X: np.ndarray, Xv: np.ndarray, Xg: np.ndarray, kind: Kind) -> np.ndarray:
    """cov(f or grad f at X, all observations): rows per test value (or per test gradient component)."""
    parts = [cross(kernel, X, Xv, kind, "value")]
    if len(Xg):
        parts.append(cross(kernel, X, Xg, kind, "grad"))
    return np.hstack(parts)
