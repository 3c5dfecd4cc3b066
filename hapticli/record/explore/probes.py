"""Probe rays: down through the region on a fixed grid, scored by where the surface may be on their path.

A candidate on the predicted surface is approached along its predicted normal; where that prediction is wrong,
the real surface may only be reachable from elsewhere (beyond the last contacts on a side, the predicted surface
curves in and faces away from the arm). Probe rays descend from the region's top (tilted as the sensor needs) on a
grid over its footprint. One that crosses the predicted surface in the region scores the posterior std where it
does, the score of a surface candidate there, so both compete on one scale (a query path in the sense of Driess et
al. 2017, scored at its expected contact); it is left out where the pad could not lie flat on the predicted surface
(Clearances.max_bend: the spring would bend to its limit and the pad land on its rim), and where it would pass the
predicted surface closely before it crosses it (Clearances.graze: the pad's rim could catch an edge that the smooth
model rounds off, a contact of the rim whose normal is wrong). One that keeps clear of the predicted surface all the
way is expected to miss; it scores MISS_WEIGHT times the likeliest surface on its path (the std times the
likelihood of f = 0 relative to its peak), where the prediction may be wrong. Each probe is flown once; one that
finds nothing is a miss, and the free space it crossed enters the model.
"""

from __future__ import annotations

import numpy as np

from hapticli.record.explore.acquisition import GRAZE_LEAD, Clearances, History
from hapticli.record.explore.aim import Aim
from hapticli.record.explore.posterior import Posterior
from hapticli.record.explore.space import UP, Space
from hapticli.record.plan import ApproachRay
from hapticli.record.reach import OVERSHOOT, TABLE_MARGIN, approach_directions

PROBE_CELLS = {2: 12, 3: 6}  # grid cells along each horizontal axis of the region
PATH_SAMPLES = 16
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


def probe_aims(rays: list[ApproachRay], posterior: Posterior, history: History, clear: Clearances) -> list[Aim]:
    """The probes that cross the predicted surface in the region, where the pad could lie flat, without
    grazing it first; each scored by the posterior std where it crosses (unsorted); none once every
    probe has been flown."""
    if not rays:
        return []
    space = posterior.space
    s = np.linspace(0.0, 1.0, PATH_SAMPLES)
    travel = np.array([r.max_travel for r in rays])[:, None] * s  # (R, K) m along each probe
    starts, dirs = np.array([r.start for r in rays]), np.array([r.direction for r in rays])
    points = starts[:, None, :] + travel[:, :, None] * dirs[:, None, :]
    mu = posterior(space.to_model(points.reshape(-1, 3))).reshape(travel.shape)
    first = np.argmax(mu < 0, axis=1)  # the first sample inside the predicted object (0: none, or the start)
    i = np.flatnonzero(first > 0)
    k = first[i]
    f0, f1 = mu[i, k - 1], mu[i, k]
    hit = travel[i, k - 1] + f0 / (f0 - f1) * (travel[i, k] - travel[i, k - 1])  # where it crosses, by interpolation
    early = (travel[i] < hit[:, None] - GRAZE_LEAD) & (mu[i] < clear.graze)
    i, hit = i[~early.any(axis=1)], hit[~early.any(axis=1)]
    targets = starts[i] + hit[:, None] * dirs[i]
    x = space.to_model(targets)
    keep = space.inside(x) & history.far_from_all(x, clear)
    i, targets, x = i[keep], targets[keep], x[keep]
    aims = _misses(rays, points, mu, posterior, history, clear)
    if not len(i):
        return aims
    _, g, var = posterior(x, grad=True, var=True)
    d = space.to_model(dirs[i])
    cos = -np.einsum("ij,ij->i", g, d) / np.maximum(np.linalg.norm(g, axis=1) * np.linalg.norm(d, axis=1), 1e-12)
    std = np.sqrt(var)
    return aims + [
        Aim(rays[j], t, float(sd), float(sd), "probe")
        for j, t, sd, c in zip(i, targets, std, cos, strict=True)
        if c >= np.cos(clear.max_bend)
    ]


def _misses(
    rays: list[ApproachRay],
    points: np.ndarray,
    mu: np.ndarray,
    posterior: Posterior,
    history: History,
    clear: Clearances,
) -> list[Aim]:
    """The probes expected to miss, clear of the predicted surface all along (points (R, K, 3), the mean
    there (R, K)), each scored MISS_WEIGHT x the likeliest surface on its path: sigma exp(-mu^2 / 2 sigma^2)
    at its best point (the target), where the surface may be although the prediction puts it elsewhere."""
    space = posterior.space
    i = np.flatnonzero(np.all(mu >= clear.graze, axis=1))
    if not len(i):
        return []
    x = space.to_model(points[i].reshape(-1, 3))
    _, var = posterior(x, var=True)
    sigma = np.sqrt(np.maximum(var, 1e-16))
    open_ = space.inside(x) & history.far_from_all(x, clear)
    likely = np.where(open_, sigma * np.exp(-0.5 * (mu[i].ravel() / sigma) ** 2), 0)
    likely = likely.reshape(len(i), -1)
    best = likely.argmax(axis=1)
    return [
        Aim(rays[j], points[j, k], float(sigma[n * PATH_SAMPLES + k]), MISS_WEIGHT * float(likely[n, k]), "probe")
        for n, (j, k) in enumerate(zip(i, best, strict=True))
        if likely[n, k] > 0
    ]
