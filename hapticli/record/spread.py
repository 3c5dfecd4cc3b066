"""`--contacts N`: approach rays spread over the side of an object that the arm can reach.

Candidates are points on the object's surface (for a planar arm: on its section with the arm's plane, with
in-plane normals), each approached from a stand-off outside the object along a direction APPROACH_TILT
off minus its normal (the pad must tilt to lie flat: that tilt is the measurement, and the detector's
clearest sign of contact).
Candidates facing the table, too close to the table, near a crease (the pad would land on an edge), or
whose stand-off line is blocked by another part of the object are dropped, and so are rays whose start
leaves the finger (the spring and the last link, behind the pad) in or too near the object, or has the
object above it: the recorder travels between rays vertically through the ray starts
(hapticli.record.travel). Farthest-point sampling in a
metric of position plus normal angle then picks N of them one at a time, keeping the first candidates it
finds reachable (inverse kinematics at start, expected contact and end of travel), so that every distinct
face gets rays before any face gets a second, as the paper's experimenter placed them by hand.
The object may be the real one (simulation) or a rough stand-in model (a bounding box on a real bench):
a guarded move only needs the ray to cross the surface somewhere within its travel.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.record.plan import DEFAULT_APPROACH_SPEED, ApproachRay, Plan
from hapticli.record.reach import (
    MAX_DOWNWARD,
    OVERSHOOT,
    STANDOFF,
    TABLE_MARGIN,
    Reach,
    approach_directions,
)

CREASE_RADIUS = 0.008  # m: no rays this close to an edge (normals turning by more than CREASE_ANGLE)
CREASE_ANGLE = np.radians(25.0)
NORMAL_WEIGHT = 0.03  # m per rad of normal difference in the spreading metric
UNREACHABLE_RADIUS = 0.015  # m (in the spreading metric) around an unreachable candidate not tried
FINGER_RADIUS = 0.012  # m around the finger's axis (pad board, spring) that must be clear at a ray start
SECTION_SPACING = 0.001  # m between candidates along a planar arm's section
SURFACE_SAMPLES = 6000  # candidates on a 3-D object's surface

DEFAULT_CONTACTS = {"stairs": 15, "halfpipe": 13}  # the paper's sessions


def _section_candidates(mesh: trimesh.Trimesh, plane_normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points along the object's section with the arm's plane (through the base), with in-plane normals."""
    lines, faces = trimesh.intersections.mesh_plane(mesh, plane_normal, np.zeros(3), return_faces=True)
    points, normals = [], []
    for (a, b), f in zip(lines, faces, strict=True):
        n = mesh.face_normals[f] - (mesh.face_normals[f] @ plane_normal) * plane_normal
        norm = np.linalg.norm(n)
        if norm < 0.5:  # the surface is nearly parallel to the plane: the pad cannot meet it head-on
            continue
        k = max(1, int(np.linalg.norm(b - a) / SECTION_SPACING))
        u = (np.arange(k) + 0.5) / k
        points.append(a + u[:, None] * (b - a))
        normals.append(np.repeat((n / norm)[None], k, axis=0))
    if not points:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(points), np.concatenate(normals)


def _surface_candidates(mesh: trimesh.Trimesh, seed: int) -> tuple[np.ndarray, np.ndarray]:
    points, faces = trimesh.sample.sample_surface(mesh, SURFACE_SAMPLES, seed=seed)
    return np.asarray(points), mesh.face_normals[faces]


def _drop_unsuitable(mesh: trimesh.Trimesh, p: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keep = (n[:, 2] >= MAX_DOWNWARD) & (p[:, 2] >= TABLE_MARGIN)
    start = p + STANDOFF * n
    keep &= start[:, 2] >= TABLE_MARGIN
    p, n, start = p[keep], n[keep], start[keep]
    if len(p) == 0:
        return p, n
    # creases: any neighbour within CREASE_RADIUS whose normal turns by more than CREASE_ANGLE
    tree = cKDTree(p)
    near_edge = np.zeros(len(p), dtype=bool)
    for i, nbrs in enumerate(tree.query_ball_point(p, CREASE_RADIUS)):
        near_edge[i] = np.any(n[nbrs] @ n[i] < np.cos(CREASE_ANGLE))
    p, n, start = p[~near_edge], n[~near_edge], start[~near_edge]
    if len(p) == 0:
        return p, n
    # the line from the stand-off to the target must meet the object first at the target
    _, index_ray, hits = mesh.ray.intersects_id(start, -n, multiple_hits=False, return_locations=True)
    first = np.full(len(p), np.inf)
    first[index_ray] = np.linalg.norm(hits - start[index_ray], axis=1)
    clear = np.abs(first - STANDOFF) < 0.002
    return p[clear], n[clear]


def _clear_at_start(mesh: trimesh.Trimesh, arm: ArmConfig, ray: ApproachRay) -> bool:
    """Whether the finger at the ray's start is clear of the object: lines along its axis and FINGER_RADIUS
    off it, from the pad back over the spring and the last link, meet nothing; nor do vertical lines up
    from the pad and the fingertip (the travel rises and descends there)."""
    d = ray.direction
    u = np.cross(d, arm.plane_normal if arm.plane_normal is not None else [0.0, 0.0, 1.0])
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(d, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(d, u)
    offsets = [np.zeros(3), FINGER_RADIUS * u, -FINGER_RADIUS * u]
    if arm.plane_normal is None:
        offsets += [FINGER_RADIUS * w, -FINGER_RADIUS * w]
    back = arm.sensor.spring_length + float(np.linalg.norm(arm.tip_xyz))
    origins = [ray.start + o for o in offsets]
    directions = [-d] * len(offsets)
    lengths = [back] * len(offsets)
    for point in (ray.start, ray.start - arm.sensor.spring_length * d):
        origins.append(point)
        directions.append(np.array([0.0, 0.0, 1.0]))
        lengths.append(np.inf)
    _, index_ray, hits = mesh.ray.intersects_id(
        np.array(origins), np.array(directions), multiple_hits=False, return_locations=True
    )
    if len(index_ray) == 0:
        return True
    distance = np.linalg.norm(np.reshape(hits, (-1, 3)) - np.array(origins)[index_ray], axis=1)
    return not np.any(distance <= np.array(lengths)[index_ray])


def _first_usable_ray(
    mesh: trimesh.Trimesh,
    arm: ArmConfig,
    p: np.ndarray,
    n: np.ndarray,
    speed: float,
    reach: Reach,
) -> ApproachRay | None:
    """The first approach direction onto (p, n) whose stand-off line is clear and which the arm reaches."""
    for d in approach_directions(n, arm.plane_normal):
        start = p - STANDOFF * d
        if start[2] < TABLE_MARGIN:
            continue
        _, _, hit = mesh.ray.intersects_id(start[None], d[None], multiple_hits=False, return_locations=True)
        if len(hit) == 0 or abs(np.linalg.norm(hit[0] - start) - STANDOFF) > 0.002:
            continue
        ray = ApproachRay(start, d, STANDOFF + OVERSHOOT, speed)
        if _clear_at_start(mesh, arm, ray) and reach.reaches(ray, p):
            return ray
    return None


def farthest_first(
    p: np.ndarray,
    n: np.ndarray,
    first: int,
    count: int,
    usable: Callable[[int], ApproachRay | None],
    covered: np.ndarray | None = None,
) -> list[ApproachRay]:
    """Up to `count` rays, in the order picked: farthest-point sampling over candidates at p (M, 3) with
    unit normals n (M, 3), in the metric of position plus NORMAL_WEIGHT per radian of normal angle, from
    candidate `first`. usable(i) is candidate i's ray, or None when the arm cannot take it: then its
    neighbours within UNREACHABLE_RADIUS are not tried either (out of reach too, and their IK is slow).
    `covered` (M,): each candidate's distance to what counts as covered before any pick (default nothing)."""
    chosen: list[ApproachRay] = []
    alive = np.ones(len(p), dtype=bool)
    dist = np.full(len(p), np.inf) if covered is None else np.asarray(covered, dtype=float).copy()
    i = first
    while len(p) and len(chosen) < count and alive.any():
        alive[i] = False
        d = np.linalg.norm(p - p[i], axis=1) + NORMAL_WEIGHT * np.arccos(np.clip(n @ n[i], -1, 1))
        ray = usable(i)
        if ray is not None:
            chosen.append(ray)
            dist = np.minimum(dist, d)
        else:
            alive &= d > UNREACHABLE_RADIUS
        i = int(np.argmax(np.where(alive, dist, -np.inf)))
    return chosen


def _order_for_travel(rays: list[ApproachRay]) -> list[ApproachRay]:
    """Greedy nearest-neighbour tour over the rays' starts, from the ray whose start is highest."""
    left = list(range(len(rays)))
    i = max(left, key=lambda k: rays[k].start[2])
    tour = [i]
    left.remove(i)
    while left:
        last = rays[tour[-1]]
        i = min(
            left,
            key=lambda k: (
                np.linalg.norm(rays[k].start - last.start)
                + NORMAL_WEIGHT * np.arccos(np.clip(rays[k].direction @ last.direction, -1, 1))
            ),
        )
        tour.append(i)
        left.remove(i)
    return [rays[k] for k in tour]


def spread_rays(
    mesh: trimesh.Trimesh, arm: ArmConfig, count: int, seed: int = 0, approach_speed: float = DEFAULT_APPROACH_SPEED
) -> Plan:
    """A plan of up to `count` reachable, well-spread approach rays onto `mesh` (in the base frame).
    Fewer rays when fewer are reachable; none is an InputError."""
    if count < 1:
        raise InputError(f"--contacts must be at least 1, got {count}")
    if arm.plane_normal is not None:
        p, n = _section_candidates(mesh, arm.plane_normal)
    else:
        p, n = _surface_candidates(mesh, seed)
    p, n = _drop_unsuitable(mesh, p, n)
    reach = Reach(arm)
    first = int(np.argmax(p[:, 2])) if len(p) else -1  # start on top: it is always approachable from above
    chosen = farthest_first(
        p, n, first, count, lambda i: _first_usable_ray(mesh, arm, p[i], n[i], approach_speed, reach)
    )
    if not chosen:
        raise InputError(
            f"no point of the object is within reach of arm '{arm.name}' "
            f"(object bounds {np.round(mesh.bounds, 3).tolist()} m)"
        )
    origin = f"{len(chosen)} rays spread over the reachable surface (asked for {count}, seed {seed})"
    plan = Plan(tuple(_order_for_travel(chosen)), approach_speed, None, origin)
    return plan.with_object(float(mesh.bounds[1, 2]), STANDOFF)
