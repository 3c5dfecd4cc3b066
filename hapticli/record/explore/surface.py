"""The predicted surface: where the posterior mean crosses zero inside the region, with normals and std.

The mean is evaluated on a coarse grid over the region (GRID_CELLS along its longest side); every grid
edge whose ends differ in sign gives a point by linear interpolation, which one Newton step along the
gradient moves onto the zero level. Only these points' gradients and variances are evaluated (the
variance is the expensive part), at most MAX_POINTS of them, picked evenly by a seeded shuffle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.record.explore.posterior import Posterior

GRID_CELLS = {2: 64, 3: 20}  # along the region's longest side
MAX_POINTS = {2: 300, 3: 400}


@dataclass(frozen=True)
class Surface:
    """Points on the predicted zero level inside the region (model coordinates)."""

    points: np.ndarray  # (m, D) m
    normals: np.ndarray  # (m, D) unit, the gradient's direction (outward)
    std: np.ndarray  # (m,) m, the posterior standard deviation of f there

    @property
    def max_std(self) -> float:
        """The largest posterior standard deviation on the predicted surface (m), 0 for none."""
        return float(self.std.max()) if len(self.std) else 0.0


def _grid(posterior: Posterior) -> tuple[list[np.ndarray], np.ndarray]:
    """The grid's axes and the mean at its nodes (shape of the grid)."""
    space = posterior.space
    cells = GRID_CELLS[space.dim]
    step = float((space.hi - space.lo).max()) / cells
    axes = [
        np.linspace(lo, hi, max(3, int(np.ceil((hi - lo) / step)) + 1))
        for lo, hi in zip(space.lo, space.hi, strict=True)
    ]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    f = posterior(nodes.reshape(-1, space.dim)).reshape(nodes.shape[:-1])
    return axes, f


def _crossings(axes: list[np.ndarray], f: np.ndarray) -> np.ndarray:
    """Linear-interpolation zero crossings on every grid edge with a sign change (k, D)."""
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    out = []
    for a in range(f.ndim):
        lo = [slice(None)] * f.ndim
        hi = [slice(None)] * f.ndim
        lo[a], hi[a] = slice(None, -1), slice(1, None)
        f0, f1 = f[tuple(lo)], f[tuple(hi)]
        edge = (f0 > 0) != (f1 > 0)
        t = f0[edge] / (f0[edge] - f1[edge])
        p0, p1 = nodes[tuple(lo)][edge], nodes[tuple(hi)][edge]
        out.append(p0 + t[:, None] * (p1 - p0))
    return np.vstack(out)


def predicted_surface(posterior: Posterior, rng: np.random.Generator) -> Surface:
    """The zero level of the posterior mean inside the region, with outward normals and std."""
    space = posterior.space
    x = _crossings(*_grid(posterior))
    if len(x) > MAX_POINTS[space.dim]:
        x = x[np.sort(rng.choice(len(x), MAX_POINTS[space.dim], replace=False))]
    f, g = posterior(x, grad=True)
    gg = np.einsum("ij,ij->i", g, g)
    x = x - (f / np.maximum(gg, 1e-12))[:, None] * g  # one Newton step onto f = 0
    x = x[space.inside(x)]
    if not len(x):
        return Surface(np.empty((0, space.dim)), np.empty((0, space.dim)), np.empty(0))
    _, g, v = posterior(x, grad=True, var=True)
    norm = np.linalg.norm(g, axis=1)
    keep = norm > 1e-6
    return Surface(x[keep], g[keep] / norm[keep, None], np.sqrt(v[keep]))
