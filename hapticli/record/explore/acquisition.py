"""Which ray next: the acquisition on the posterior, and the rays that could test it.

Candidates are the predicted surface's points (surface.py). A candidate is dropped when it lies too close
to the table, faces down, or is near a place already touched, a segment already crossed in free air, or
a target that proved unreachable. The others are scored by the posterior standard deviation there (the
surface is least known where it is largest; Dragiev et al. 2013, Yi et al. 2016) and, best first, turned
into rays along the directions the sensor needs (reach.approach_directions), each from a stand-off that
grows with the std (the real surface may be nearer than predicted) and with travel to the predicted
surface plus OVERSHOOT plus STD_TRAVEL stds (it may also be farther). A ray is skipped when its travel
meets the predicted surface early (it would collide), its finger or the vertical travel to its start is
well inside the predicted object (INSIDE: near the predicted surface the prediction is not sure
enough to refuse a ray), or it leaves the region; inverse kinematics is left to the planner, for
the best rays only, since it is the expensive test.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.record.explore.aim import Aim
from hapticli.record.explore.posterior import Posterior
from hapticli.record.explore.surface import Surface
from hapticli.record.plan import ApproachRay
from hapticli.record.reach import MAX_DOWNWARD, OVERSHOOT, STANDOFF, TABLE_MARGIN, approach_directions

TOUCHED_RADIUS = 0.012  # m: no target this close to a contact
CROSSED_RADIUS = 0.008  # m: nor to a free-space point (the surface is not there)
FAILED_RADIUS = 0.015  # m: nor to a target whose rays could not be reached
STD_STANDOFF = 1.0  # stds added to the stand-off
STD_TRAVEL = 2.5  # stds of travel beyond the predicted surface (plus OVERSHOOT)
MAX_STANDOFF = 0.06  # m
CLEARANCE = 0.003  # m: the approach stops checking this far before its target
INSIDE = 0.01  # m: how deep inside the predicted object a ray's path, finger or travel may not go
PATH_POINTS = 8  # checks of f along the approach before the target
TOP_CANDIDATES = 80  # ranked candidates turned into rays per choice


@dataclass
class History:
    """Where the rays went so far (model coordinates, m)."""

    touched: np.ndarray  # (k, D) contacts
    crossed: np.ndarray  # (j, D) free-space points
    failed: np.ndarray  # (i, D) targets no ray of which could be reached

    def far_from_all(self, x: np.ndarray) -> np.ndarray:
        """Which points (m, D) keep every radius to the places already visited (m,) bool."""
        return _far(x, self.touched, TOUCHED_RADIUS) & _far(x, self.crossed, CROSSED_RADIUS) & self.far_from_failed(x)

    def far_from_failed(self, x: np.ndarray) -> np.ndarray:
        """Which points (m, D) are not near a target that could not be reached (m,) bool."""
        return _far(x, self.failed, FAILED_RADIUS)


def _far(x: np.ndarray, places: np.ndarray, radius: float) -> np.ndarray:
    """Which points (m, D) lie farther than radius from every place (k, D) (m,) bool."""
    if not len(places) or not len(x):
        return np.ones(len(x), dtype=bool)
    d2 = ((x[:, None, :] - places[None, :, :]) ** 2).sum(axis=2)
    return d2.min(axis=1) > radius**2


def scored(surface: Surface, posterior: Posterior, history: History) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the usable candidates, best first, and their scores (the posterior std, m)."""
    space = posterior.space
    p, n = space.to_base(surface.points), space.to_base(surface.normals)
    usable = (p[:, 2] >= TABLE_MARGIN) & (n[:, 2] >= MAX_DOWNWARD) & history.far_from_all(surface.points)
    index = np.flatnonzero(usable)
    order = index[np.argsort(-surface.std[index], kind="stable")]
    return order, surface.std[order]


def _clear(posterior: Posterior, arm: ArmConfig, ray: ApproachRay, standoff: float, travel_height: float) -> bool:
    """The approach up to near the target, the finger behind the start and the vertical line from the
    start up to the travel height, all outside the predicted object."""
    d = ray.direction
    back = arm.sensor.spring_length + float(np.linalg.norm(arm.tip_xyz))
    along = ray.start + np.linspace(0.0, standoff - CLEARANCE - 0.005, PATH_POINTS)[:, None] * d
    finger = ray.start - np.linspace(0.0, back, 4)[1:, None] * d
    rise = ray.start + np.linspace(0.0, max(travel_height - ray.start[2], 0.0), 4)[1:, None] * np.array([0.0, 0.0, 1.0])
    x = posterior.space.to_model(np.vstack([along, finger, rise]))
    return bool(np.all(posterior(x) > -INSIDE))


def _ray(
    posterior: Posterior, arm: ArmConfig, p: np.ndarray, d: np.ndarray, std: float, speed: float, travel_height: float
) -> ApproachRay | None:
    """The ray onto target p (3,) along d (3,), or None where it cannot be flown safely."""
    space = posterior.space
    standoff = min(STANDOFF + STD_STANDOFF * std, MAX_STANDOFF)
    start = p - standoff * d
    if not (TABLE_MARGIN <= start[2] <= travel_height):
        return None
    travel = standoff + OVERSHOOT + STD_TRAVEL * std
    if d[2] < 0:  # the end stays above the table margin
        travel = min(travel, (start[2] - TABLE_MARGIN) / -d[2])
    if travel < standoff + 0.005:
        return None
    ray = ApproachRay(start, d, float(travel), speed)
    end = space.to_model(ray.point(travel))
    if not space.inside(end, -OVERSHOOT)[0]:
        return None
    return ray if _clear(posterior, arm, ray, standoff, travel_height) else None


def surface_aims(
    surface: Surface, posterior: Posterior, history: History, arm: ArmConfig, speed: float, travel_height: float
) -> Iterator[Aim]:
    """Rays onto the best candidates (TOP_CANDIDATES of them), best first: every approach direction of
    each that can be flown without meeting the predicted object."""
    space = posterior.space
    order, scores = scored(surface, posterior, history)
    for i, score in zip(order[:TOP_CANDIDATES], scores[:TOP_CANDIDATES], strict=False):
        p = space.to_base(surface.points[i])[0]
        n = space.to_base(surface.normals[i])[0]
        n /= np.linalg.norm(n)
        for d in approach_directions(n, space.plane_normal):
            ray = _ray(posterior, arm, p, d, float(surface.std[i]), speed, travel_height)
            if ray is not None:
                yield Aim(ray, p, float(surface.std[i]), float(score), "posterior")
