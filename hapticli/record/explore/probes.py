"""Probe rays: straight down through the region on a fixed grid, scored by where the surface may be.

A candidate on the predicted surface is approached along its predicted normal; where that prediction is
wrong, the real surface may only be reachable from elsewhere (the box prior's wall of a stair's unseen
slope faces sideways, out of the arm's reach). Probe rays descend from the region's top (tilted as the
sensor needs) on a grid over its footprint. Each is scored by the most likely surface along its path
(after Driess et al. 2017, query paths): at path point k the posterior std times the likelihood of
f = 0 relative to its peak, sigma_k exp(-mu_k^2 / 2 sigma_k^2) (Driess et al. 2017 integrate the variance
along the path instead), weighted down since it is expected to miss; a probe that crosses the predicted
surface scores the std there, the score of a surface candidate, so both compete on one scale. Each probe
is flown once; one that finds nothing is a miss, and the free space it crossed enters the model.
"""

from __future__ import annotations

import numpy as np

from hapticli.record.explore.acquisition import History
from hapticli.record.explore.aim import Aim
from hapticli.record.explore.posterior import Posterior
from hapticli.record.explore.space import UP, Space
from hapticli.record.plan import ApproachRay
from hapticli.record.reach import OVERSHOOT, TABLE_MARGIN, approach_directions

PROBE_CELLS = {2: 12, 3: 6}  # grid cells along each horizontal axis of the region
PATH_SAMPLES = 12
MISS_WEIGHT = 0.3  # a probe expected to miss is worth this much of one expected to touch (a miss is no touch)


def probe_rays(space: Space, speed: float) -> list[ApproachRay]:
    """The fixed probes: from the region's top at the centres of a grid over its footprint, down to the
    table margin (or out of the region grown by OVERSHOOT), along each tilt the sensor may come in with."""
    cells = PROBE_CELLS[space.dim]
    horizontal = [
        (lo + (np.arange(cells) + 0.5) * (hi - lo) / cells) for lo, hi in zip(space.lo[:-1], space.hi[:-1], strict=True)
    ]
    grid = np.stack(np.meshgrid(*horizontal, indexing="ij"), axis=-1).reshape(-1, space.dim - 1)
    top = float(space.hi[-1])
    rays = []
    for u in grid:
        start = space.to_base(np.append(u, top))[0]
        for d in approach_directions(UP, space.plane_normal):
            travel = (top - TABLE_MARGIN) / -d[2]
            horizontal_d = space.to_model(d)[0][:-1]
            for axis, du in enumerate(horizontal_d):
                if abs(du) > 1e-9:
                    wall = (space.hi[axis] + OVERSHOOT) if du > 0 else (space.lo[axis] - OVERSHOOT)
                    travel = min(travel, (wall - u[axis]) / du)
            rays.append(ApproachRay(start, d, float(travel), speed))
    return rays


def probe_aims(rays: list[ApproachRay], posterior: Posterior, history: History) -> list[Aim]:
    """The probes worth flying (unsorted): one that crosses the predicted surface in the region scores the
    std where it does, like a surface candidate; one expected to miss scores MISS_WEIGHT times the
    likeliest surface along its path."""
    space = posterior.space
    s = np.linspace(0.0, 1.0, PATH_SAMPLES)
    points = np.concatenate([[r.point(si * r.max_travel) for si in s] for r in rays])
    x = space.to_model(points)
    mu, var = posterior(x, var=True)
    sigma = np.sqrt(np.maximum(var, 1e-16))
    shape = (len(rays), PATH_SAMPLES)
    inside = (mu < 0).reshape(shape)
    first = np.where(inside.any(axis=1), inside.argmax(axis=1), PATH_SAMPLES)  # the first sample inside
    k = np.arange(PATH_SAMPLES)
    crossing = k[None, :] == first[:, None]
    before = k[None, :] < first[:, None]
    likely = (MISS_WEIGHT * sigma * np.exp(-0.5 * (mu / sigma) ** 2)).reshape(shape)
    score = np.where(crossing, sigma.reshape(shape), np.where(before & ~inside.any(axis=1)[:, None], likely, -np.inf))
    score[~(space.inside(x) & history.far_from_all(x)).reshape(shape)] = -np.inf
    best = score.argmax(axis=1)
    aims = []
    for i, ray in enumerate(rays):
        if np.isfinite(score[i, best[i]]):
            j = i * PATH_SAMPLES + best[i]
            aims.append(Aim(ray, points[j], float(sigma[j]), float(score[i, best[i]]), "probe"))
    return aims
