"""Covariance blocks between function values and gradients, for any radial kernel in any dimension.

Observations are ordered as [values at Xv (nv); gradients at Xg, point-major (ng * D)]. The same
`cross` builds the training matrix, the test cross-covariance and the gradient of the prediction, so the
block formulas exist once (see kernels.py for their derivation). Blocks are filled one (a, b) component
pair at a time through strided views, so no (n, n, D, D) temporaries are made.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hapticli.gpis.kernels import Kernel

Kind = Literal["value", "grad"]


def cross(kernel: Kernel, U: np.ndarray, V: np.ndarray, u: Kind, v: Kind) -> np.ndarray:
    """cov(obs_u at U, obs_v at V) as a 2-D matrix; gradient rows/columns are point-major (i*D + a)."""
    nu, D = U.shape
    nv = len(V)
    d = [U[:, a, None] - V[None, :, a] for a in range(D)]  # d_a = u_a - v_a, each (nu, nv)
    r = np.sqrt(sum(da * da for da in d))
    if u == "value" and v == "value":
        return kernel.phi(r)
    psi1 = kernel.psi1(r)
    if u == "grad" and v == "value":
        out = np.empty((nu, D, nv))
        for a in range(D):
            np.multiply(psi1, d[a], out=out[:, a, :])
        return out.reshape(nu * D, nv)
    if u == "value" and v == "grad":
        out = np.empty((nu, nv, D))
        for b in range(D):
            np.multiply(psi1, d[b], out=out[:, :, b])
            np.negative(out[:, :, b], out=out[:, :, b])
        return out.reshape(nu, nv * D)
    psi2 = kernel.psi2(r)
    out = np.empty((nu, D, nv, D))
    for a in range(D):
        for b in range(a, D):
            block = out[:, a, :, b]
            np.multiply(d[a], d[b], out=block)
            block *= psi2
            if a == b:
                block += psi1
            np.negative(block, out=block)
            if b != a:
                out[:, b, :, a] = block
    return out.reshape(nu * D, nv * D)


def joint(kernel: Kernel, Xv: np.ndarray, Xg: np.ndarray) -> np.ndarray:
    """The prior covariance of all observations: values at Xv and gradients at Xg."""
    nv, ng, D = len(Xv), len(Xg), Xv.shape[1]
    K = np.empty((nv + ng * D, nv + ng * D))
    K[:nv, :nv] = cross(kernel, Xv, Xv, "value", "value")
    if ng:
        K[:nv, nv:] = cross(kernel, Xv, Xg, "value", "grad")
        K[nv:, :nv] = K[:nv, nv:].T
        K[nv:, nv:] = cross(kernel, Xg, Xg, "grad", "grad")
    return K


def joint_bytes(nv: int, ng: int, dim: int) -> int:
    """Peak memory of `joint` plus its Cholesky factor: the matrix, one block temporary, the factor."""
    m = nv + ng * dim
    return 8 * (3 * m * m)


def prediction_cross(kernel: Kernel, X: np.ndarray, Xv: np.ndarray, Xg: np.ndarray, kind: Kind) -> np.ndarray:
    """cov(f or grad f at X, all observations): rows per test value (or per test gradient component)."""
    parts = [cross(kernel, X, Xv, kind, "value")]
    if len(Xg):
        parts.append(cross(kernel, X, Xg, kind, "grad"))
    return np.hstack(parts)
