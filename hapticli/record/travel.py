"""Collision-free travel between rays: straight pad legs via a safe height, solved before the arm moves.

From where the pad is (a ray's start after the retract, or the parking pose) the pad rises vertically to
the safe height, crosses at that height to above the next ray's start and descends vertically to it. The
safe height lies above the object's bounding box (plans made for a known object) or is the plan's own
`safe_height`; ray starts are outside the object by a plan's contract and nothing overhangs them, so the
vertical legs are clear, and the crossing is above everything. Every leg is a Cartesian straight line of
the pad solved by inverse kinematics sample by sample with a continuity check (solve_line): no leg is
ever replaced by a joint-space move, which could sweep the pad through the object or the table.

Where the finger turns matters for reach: a few routes differ only in that (keep the finger's direction
and turn at the safe height; turn to pointing down at the safe height; turn while rising and descending;
travel with the next ray's direction). The first whose every leg can be followed is taken; when none can,
the ray is unreachable and the arm does not move.
"""

from __future__ import annotations

import itertools

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import Unreachable
from hapticli.record.path import JointPath, solve_line
from hapticli.record.plan import ApproachRay

DOWN = np.array([0.0, 0.0, -1.0])
Waypoint = tuple[np.ndarray, np.ndarray]  # pad centre (3,), finger direction (3,)


def _routes(pad: np.ndarray, d_now: np.ndarray, ray: ApproachRay, safe_height: float) -> list[list[Waypoint]]:
    """Candidate waypoint sequences from (pad, d_now) to the ray's start, the one that most often works
    first (for the planar arm pointing down high over the table keeps every joint well within its range)."""
    lift = np.array([pad[0], pad[1], max(pad[2], safe_height)])
    over = np.array([ray.start[0], ray.start[1], max(ray.start[2], safe_height)])
    d_ray = ray.direction
    here, there = (pad, d_now), (ray.start, d_ray)
    return [
        [here, (lift, DOWN), (over, DOWN), there],
        [here, (lift, d_now), (over, d_now), (over, d_ray), there],
        [here, (lift, d_now), (lift, DOWN), (over, DOWN), (over, d_ray), there],
        [here, (lift, d_now), (lift, d_ray), (over, d_ray), there],
        [here, (lift, d_ray), (over, d_ray), there],
    ]


def _solve_route(arm: ArmConfig, route: list[Waypoint], q: np.ndarray) -> list[JointPath]:
    """Every leg of the route, each from where the previous ended (the first from q, the arm's pose)."""
    legs: list[JointPath] = []
    for (a, d_a), (b, d_b) in itertools.pairwise(route):
        if np.linalg.norm(b - a) < 1e-4 and d_a @ d_b > np.cos(1e-3):
            continue
        leg = solve_line(arm, a, b, d_a, d_b, q, q0_is_start=True)
        legs.append(leg)
        q = leg.q[-1]
    return legs


def plan_travel(
    arm: ArmConfig, q_now: np.ndarray, pad: np.ndarray, d_now: np.ndarray, ray: ApproachRay, safe_height: float
) -> list[JointPath]:
    """The legs (continuous joint paths, each starting where the previous ends, the first at q_now) that
    take the pad from `pad` (finger along d_now) to the ray's start; raises Unreachable naming the last
    reason when no route can be followed."""
    reason = ""
    for route in _routes(np.asarray(pad, dtype=float), np.asarray(d_now, dtype=float), ray, safe_height):
        try:
            return _solve_route(arm, route, np.asarray(q_now, dtype=float))
        except Unreachable as exc:
            reason = str(exc)
    raise Unreachable(
        f"no straight travel via the safe height {safe_height:.3f} m to the ray's start "
        f"{np.round(ray.start, 3).tolist()}: {reason}"
    )
