"""Which ray next: the acquisition on the posterior, and the rays that could test it.

Candidates are the predicted surface's points (surface.py). A candidate is dropped when it lies too close to the
table, faces down, or is near a place already touched or a segment already crossed in free air. The others are
scored by the posterior standard deviation there (the surface is least known where it is largest; Dragiev et al.
2013, Yi et al. 2016) and, best first, turned into rays along the directions the sensor needs
(reach.approach_directions), each from a stand-off that grows with the std (the real surface may be nearer than
predicted) and with travel to the predicted surface plus OVERSHOOT plus STD_TRAVEL stds (it may also be farther). A
ray is skipped when it does not keep its Clearances: its start clearly outside the predicted object (the travel must
touch nothing there), its approach clear of the predicted surface until shortly before the target (the pad's rim
must not graze an edge the smooth model rounds off), its finger, the vertical travel to its start and the rest of
its approach not deep inside (near the predicted surface the prediction is not sure enough to refuse a ray); or when
it leaves the region. Inverse kinematics is left to the planner, for the best rays only, since it is the expensive
test; a ray like one that proved unreachable (near its target, along about its direction) is not tested again.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from hapticli.config.arm import ArmConfig
from hapticli.record.explore.aim import Aim
from hapticli.record.explore.posterior import Posterior
from hapticli.record.explore.space import Space
from hapticli.record.explore.surface import Surface
from hapticli.record.plan import ApproachRay
from hapticli.record.reach import MAX_DOWNWARD, OVERSHOOT, STANDOFF, TABLE_MARGIN, approach_directions

# m: no target this close to a contact or an earlier target (by dimension: a planar arm's profile is short,
# its reachable part holds about 20 touches 15 mm apart)
TOUCHED_RADIUS = {2: 0.006, 3: 0.012}
CROSSED_RADIUS = 0.008  # m: nor to a free-space point (the surface is not there)
# m: and, under the STRICT clearances, in the arm's plane none this close to a contact the pad made on its rim:
# there the rim caught an edge first (the stairs' steps, the halfpipe's lips), and a ray near it lands on the
# rim again (its point up to 10 mm inside the object, its normal wrong). In 3-D none: there a rim contact is
# as often on a curved face as at an edge (half the round stairs' contacts, most of them 6-11 degrees off)
RIM_RADIUS = {2: 0.012, 3: 0.0}
FAILED_RADIUS = 0.015  # m: no ray onto a target this close to one that could not be reached
FAILED_ANGLE = np.radians(12.0)  # along about the same direction
STD_STANDOFF = 1.0  # stds added to the stand-off
STD_TRAVEL = 2.5  # stds of travel beyond the predicted surface (plus OVERSHOOT)
MAX_STANDOFF = 0.06  # m
CLEARANCE = 0.003  # m: the approach stops checking this far before its target
PATH_POINTS = 8  # checks of f along the approach before the target
GRAZE_LEAD = 0.015  # m before the target from where the approach need not keep its graze clearance
TOP_CANDIDATES = 80  # ranked candidates turned into rays per choice


@dataclass(frozen=True)
class Clearances:
    """How far from the predicted object a ray must keep (f in m; the free-space value is 10 mm)."""

    start: float  # at the ray's start: the travel there must not touch
    graze: float  # along the approach until GRAZE_LEAD before the target: the pad's rim must not graze
    inside: float  # how deep inside the predicted object the finger, the rise and the approach may go
    max_bend: float  # rad: the largest angle between a probe and the predicted normal where it hits
    off_rims: bool  # whether targets keep RIM_RADIUS from the contacts made on the pad's rim


# the clearances tried first (about the pad's radius); when no ray keeps them, the relaxed ones, so that an
# object the prediction has wrapped too tightly is still explored rather than the session ended
STRICT = Clearances(start=0.006, graze=0.006, inside=0.01, max_bend=np.radians(30.0), off_rims=True)
RELAXED = Clearances(start=0.0, graze=-0.01, inside=0.02, max_bend=np.radians(40.0), off_rims=False)


@dataclass
class History:
    """Where the rays went so far (model coordinates, m)."""

    touched: np.ndarray  # (k, D) contacts, and every target aimed at (a ray may touch elsewhere)
    crossed: np.ndarray  # (j, D) free-space points
    failed_at: np.ndarray  # (i, D) targets of rays that could not be reached
    failed_along: np.ndarray  # (i, 3) those rays' directions (base frame)
    rims: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))  # (r, D) contacts made on the pad's rim

    def far_from_all(self, x: np.ndarray, clear: Clearances) -> np.ndarray:
        """Which points (m, D) keep their distance to the places touched or crossed, and to the rim contacts
        where `clear` says so (m,) bool."""
        far = _far(x, self.touched, TOUCHED_RADIUS[x.shape[1]]) & _far(x, self.crossed, CROSSED_RADIUS)
        rim = RIM_RADIUS[x.shape[1]]
        return far & _far(x, self.rims, rim) if clear.off_rims and rim > 0 else far

    def refused(self, target: np.ndarray, direction: np.ndarray) -> bool:
        """Whether a ray onto target (D,) along direction (3,) is like one that could not be reached."""
        near = np.sum((self.failed_at - target) ** 2, axis=1) < FAILED_RADIUS**2
        return bool(np.any(near & (self.failed_along @ direction > np.cos(FAILED_ANGLE))))

    def fail(self, target: np.ndarray, direction: np.ndarray) -> None:
        """Remember a ray onto target (D,) along direction (3,) that could not be reached."""
        self.failed_at = np.vstack([self.failed_at, target])
        self.failed_along = np.vstack([self.failed_along, direction])


def _far(x: np.ndarray, places: np.ndarray, radius: float) -> np.ndarray:
    """Which points (m, D) lie farther than radius from every place (k, D) (m,) bool."""
    if not len(places) or not len(x):
        return np.ones(len(x), dtype=bool)
    return cKDTree(places).query(x, distance_upper_bound=radius)[0] > radius


def scored(
    surface: Surface, posterior: Posterior, history: History, clear: Clearances
) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the candidates usable under `clear`, best first, and their scores (the posterior std, m)."""
    space = posterior.space
    p, n = space.to_base(surface.points), space.to_base(surface.normals)
    usable = (p[:, 2] >= TABLE_MARGIN) & (n[:, 2] >= MAX_DOWNWARD) & history.far_from_all(surface.points, clear)
    index = np.flatnonzero(usable)
    order = index[np.argsort(-surface.std[index], kind="stable")]
    return order, surface.std[order]


def open_std(surface: Surface, posterior: Posterior, history: History) -> float:
    """The largest posterior std (m) on the predicted surface where a touch may still go: the usable
    candidates, less those near a target that proved out of reach (what no ray can touch never becomes
    known, so it must not keep a session going); 0 for none."""
    order, scores = scored(surface, posterior, history, RELAXED)
    if not len(order):
        return 0.0
    reachable = _far(surface.points[order], history.failed_at, FAILED_RADIUS)
    return float(scores[reachable].max()) if reachable.any() else 0.0


def _checkpoints(arm: ArmConfig, ray: ApproachRay, standoff: float, travel_height: float) -> np.ndarray:
    """Where a ray must keep clear of the predicted object (k, 3): the start, the finger behind it, the
    vertical line from it up to the travel height and the approach up to near the target (PATH_POINTS)."""
    d = ray.direction
    back = arm.sensor.spring_length + float(np.linalg.norm(arm.tip_xyz))
    finger = ray.start - np.linspace(0.0, back, 4)[:, None] * d
    rise = ray.start + np.linspace(0.0, max(travel_height - ray.start[2], 0.0), 4)[1:, None] * np.array([0.0, 0.0, 1.0])
    along = ray.start + np.linspace(0.0, standoff - CLEARANCE - 0.005, PATH_POINTS + 1)[1:, None] * d
    return np.vstack([finger, rise, along])


def _floors(clear: Clearances, standoff: float) -> np.ndarray:
    """The f each of _checkpoints' points must exceed (k,): the start clearance at the start, minus the
    inside depth along the finger and the rise, and on the approach the graze clearance until GRAZE_LEAD
    before the target (the pad's rim must not graze the surface on the way), minus the inside depth after."""
    along = np.linspace(0.0, standoff - CLEARANCE - 0.005, PATH_POINTS + 1)[1:]
    approach = np.where(along < standoff - GRAZE_LEAD, clear.graze, -clear.inside)
    return np.concatenate([[clear.start], np.full(6, -clear.inside), approach])


def _ray(
    space: Space, p: np.ndarray, d: np.ndarray, std: float, speed: float, travel_height: float
) -> ApproachRay | None:
    """The ray onto target p (3,) along d (3,) with its stand-off and travel, or None where it would start
    or end out of bounds."""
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
    return ray if space.inside(space.to_model(ray.point(travel)), -OVERSHOOT)[0] else None


def surface_aims(
    surface: Surface,
    posterior: Posterior,
    history: History,
    arm: ArmConfig,
    speed: float,
    travel_height: float,
    clear: Clearances,
) -> Iterator[Aim]:
    """Rays onto the best candidates (TOP_CANDIDATES of them), best first: every approach direction of
    each that keeps its clearances from the predicted object."""
    space = posterior.space
    order, scores = scored(surface, posterior, history, clear)
    for i, score in zip(order[:TOP_CANDIDATES], scores[:TOP_CANDIDATES], strict=False):
        p = space.to_base(surface.points[i])[0]
        n = space.to_base(surface.normals[i])[0]
        std = float(surface.std[i])
        rays = [
            _ray(space, p, d, std, speed, travel_height)
            for d in approach_directions(n / np.linalg.norm(n), space.plane_normal)
        ]
        rays = [r for r in rays if r is not None]
        if not rays:
            continue
        standoff = min(STANDOFF + STD_STANDOFF * std, MAX_STANDOFF)
        checks = np.vstack([_checkpoints(arm, r, standoff, travel_height) for r in rays])
        f = posterior(space.to_model(checks)).reshape(len(rays), -1)
        for ray, ok in zip(rays, np.all(f > _floors(clear, standoff), axis=1), strict=True):
            if ok:
                yield Aim(ray, p, std, float(score), "posterior")
