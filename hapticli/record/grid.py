"""The blind plan: a regular grid of approach rays into the region, knowing nothing of the object in it.

The baseline that `--explore` is measured against (benchmarks/exploration.py): it sees what the explorer
sees (the region, the arm) but never looks at a contact. Rays start on the region's faces, from above and
from the sides (a planar arm: the top and the sides of the region's section with the arm's plane), one per
point of a lattice GRID_SPACING apart on each face, each tilted APPROACH_TILT off the face's inward normal
as the sensor needs (reach.approach_directions). A ray may cross the whole region, down to TABLE_MARGIN
over the table, as far as the arm reaches along it (path.solve_ray). The lattice does not depend on the
count and the rays are taken farthest-first (spread.farthest_first, from the top's centre), so the plan is
ordered coarse to fine: the first k rays of any larger grid plan are the k-ray grid plan, itself spread
over the faces, and a k-touch grid can be scored on a prefix of one long session.
"""

from __future__ import annotations

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.kinematics.chain import Unreachable
from hapticli.record.explore import Region
from hapticli.record.path import solve_ray, tip_for_pad
from hapticli.record.plan import DEFAULT_APPROACH_SPEED, SAFE_MARGIN, ApproachRay, Plan
from hapticli.record.reach import TABLE_MARGIN, Reach, approach_directions
from hapticli.record.spread import farthest_first

GRID_SPACING = 0.003  # m between neighbouring ray starts on a face of the region
MIN_TRAVEL = 0.02  # m: a ray the arm can follow for less than this would only graze the region's face
UP = np.array([0.0, 0.0, 1.0])


Faces = tuple[np.ndarray, np.ndarray, np.ndarray]  # ray starts (K, 3), outward normals (K, 3), edge distances (K,)


def _lattice(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (K, len(lo)) of a regular lattice over the box lo..hi, GRID_SPACING apart and centred in it,
    and their distances (K,) to the box's boundary."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    axes = []
    for a, b in zip(lo, hi, strict=True):
        k = max(1, int((b - a) / GRID_SPACING))
        axes.append(a + (b - a) * (np.arange(k) + 0.5) / k)
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lo))
    return points, np.min(np.minimum(points - lo, hi - points), axis=1)


def _face(points: np.ndarray, edge: np.ndarray, normal: np.ndarray) -> Faces:
    return points, np.tile(normal, (len(points), 1)), edge


def _joined(faces: list[Faces]) -> Faces:
    return tuple(np.concatenate([f[k] for f in faces]) for k in range(3))  # type: ignore[return-value]


def _plane_faces(region: Region, plane_normal: np.ndarray) -> Faces:
    """The top and the two sides of the region's section with the arm's (vertical) plane through the base."""
    h = np.cross(plane_normal, UP)
    h /= np.linalg.norm(h)
    t_lo, t_hi = -np.inf, np.inf  # the range of t for which t * h lies in the box's footprint
    for axis in (0, 1):
        if abs(h[axis]) > 1e-9:
            ends = sorted([region.lo[axis] / h[axis], region.hi[axis] / h[axis]])
            t_lo, t_hi = max(t_lo, ends[0]), min(t_hi, ends[1])
        elif not region.lo[axis] <= 0.0 <= region.hi[axis]:
            t_lo, t_hi = np.inf, -np.inf
    if not t_lo < t_hi:
        raise InputError(f"region {region.text()}: the box does not cross the arm's plane (normal {plane_normal})")
    z_lo, z_hi = max(region.lo[2], TABLE_MARGIN), region.hi[2]
    top, top_edge = _lattice([t_lo], [t_hi])
    side, side_edge = _lattice([z_lo], [z_hi])
    return _joined(
        [
            _face(top * h + z_hi * UP, top_edge, UP),
            _face(t_lo * h + side * UP, side_edge, -h),
            _face(t_hi * h + side * UP, side_edge, h),
        ]
    )


def _box_faces(region: Region) -> Faces:
    """The region's top and its four sides."""
    lo, hi = region.lo.copy(), region.hi
    lo[2] = max(lo[2], TABLE_MARGIN)
    top, top_edge = _lattice(lo[:2], hi[:2])
    faces = [_face(np.column_stack([top, np.full(len(top), hi[2])]), top_edge, UP)]
    for axis in (0, 1):
        other = 1 - axis
        lattice, edge = _lattice([lo[other], lo[2]], [hi[other], hi[2]])
        for side, value in ((-1.0, lo[axis]), (1.0, hi[axis])):
            p = np.zeros((len(lattice), 3))
            p[:, axis], p[:, other], p[:, 2] = value, lattice[:, 0], lattice[:, 1]
            faces.append(_face(p, edge, side * np.eye(3)[axis]))
    return _joined(faces)


def _crossing(region: Region, start: np.ndarray, direction: np.ndarray) -> float:
    """How far (m) a ray from `start` on the region's boundary runs inside the region and above
    TABLE_MARGIN (the finger stays clear of the table)."""
    lo = np.array([region.lo[0], region.lo[1], max(region.lo[2], TABLE_MARGIN)])
    exits = [
        ((region.hi[k] if direction[k] > 0 else lo[k]) - start[k]) / direction[k]
        for k in range(3)
        if abs(direction[k]) > 1e-9
    ]
    return float(min(min(exits), 1.0))


def _usable_ray(
    region: Region, reach: Reach, start: np.ndarray, normal: np.ndarray, speed: float
) -> ApproachRay | None:
    """The first approach direction from `start` into the region that the arm can follow for MIN_TRAVEL
    at least; its travel ends where the region, the table margin or the arm's reach does."""
    arm = reach.arm
    for d in approach_directions(normal, arm.plane_normal):
        travel = _crossing(region, start, d)
        if travel < MIN_TRAVEL or np.linalg.norm(tip_for_pad(arm, start, d) - reach.shoulder) > reach.radius:
            continue
        try:
            path = solve_ray(arm, ApproachRay(start, d, travel, speed), reach.q_home)
        except Unreachable:
            continue
        if path.length >= MIN_TRAVEL:
            return ApproachRay(start, d, path.length, speed)
    return None


def grid_plan(region: Region, arm: ArmConfig, count: int, approach_speed: float = DEFAULT_APPROACH_SPEED) -> Plan:
    """Up to `count` reachable rays of the blind grid into `region`, coarse to fine (see the module); fewer
    when fewer are reachable, none an InputError. Travel between rays passes over the region's top."""
    if count < 1:
        raise InputError(f"grid: the number of rays must be at least 1, got {count}")
    if arm.plane_normal is not None:
        starts, normals, edge = _plane_faces(region, np.asarray(arm.plane_normal, dtype=float))
    else:
        starts, normals, edge = _box_faces(region)
    reach = Reach(arm)
    top = np.flatnonzero(normals[:, 2] > 0.5)
    first = int(top[np.argmax(edge[top])])  # the centre of the top
    chosen = farthest_first(  # a face's edges count as covered: its first ray goes to its middle
        starts,
        normals,
        first,
        count,
        lambda i: _usable_ray(region, reach, starts[i], normals[i], approach_speed),
        covered=edge,
    )
    if not chosen:
        raise InputError(f"region {region.text()}: no ray into it is within reach of arm '{arm.name}'")
    origin = f"{len(chosen)} rays of a blind grid over the region {region.text()} (asked for {count})"
    return Plan(tuple(chosen), approach_speed, float(region.hi[2] + SAFE_MARGIN), origin)
