"""Approach rays as joint-space paths: inverse kinematics sampled along the straight line of the pad.

The recorder streams these joint vectors as set-points, so the pad moves on the ray's straight line (to
within the sampling step) rather than on whatever curve a joint-space interpolation would take. Solving
the whole ray before moving tells up front whether it can be reached, and how far.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import Unreachable, inverse
from hapticli.record.plan import ApproachRay

PATH_STEP = 0.002  # m between IK samples along a ray: set-point spacing of a guarded move
TRAVEL_STEP = 0.005  # m between IK samples of a travel move


def tip_for_pad(arm: ArmConfig, pad: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Fingertip position that puts the unbent spring's pad centre at `pad` with the finger along
    `direction` (the spring leaves the tip along the finger, hapticli.kinematics.spring)."""
    return np.asarray(pad, dtype=float) - arm.sensor.spring_length * np.asarray(direction, dtype=float)


def pad_pose_ik(
    arm: ArmConfig, pad: np.ndarray, direction: np.ndarray, q0: np.ndarray | None, restarts: int = 8
) -> np.ndarray:
    """Joint angles that put the pad at `pad` with the finger along `direction`; raises Unreachable.
    `restarts`: random starts after q0 and mid-range (fewer: faster failures, more missed solutions)."""
    return inverse(arm, tip_for_pad(arm, pad, direction), direction, q0, restarts=restarts)


@dataclass(frozen=True)
class JointPath:
    """A pad motion solved into joint space: path parameter s (K,) in metres (pad travel, plus
    TURN_LENGTH per radian of finger turn) and joint vectors q (K,J), continuous in joint space."""

    s: np.ndarray
    q: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])


@dataclass(frozen=True)
class RayPath(JointPath):
    """An approach ray solved into joint space (s is the distance along the ray)."""

    ray: ApproachRay

    @property
    def complete(self) -> bool:
        """True when the whole max travel is reachable; otherwise the path ends where reach ends."""
        return bool(self.s[-1] >= self.ray.max_travel - 1e-9)


TURN_LENGTH = 0.07  # m of path per radian of finger turn: paces a turn in place like a short move
MAX_JOINT_STEP = 0.25  # rad between neighbouring samples; more means IK jumped to another branch
SUBDIVISIONS = 5  # halvings of a travel step before a large joint step counts as a branch change


def _direction_at(d_from: np.ndarray, d_to: np.ndarray, u: float) -> np.ndarray:
    """The finger direction a fraction u of the way (great circle) from d_from to d_to."""
    axis = np.cross(d_from, d_to)
    norm = float(np.linalg.norm(axis))
    angle = float(np.arctan2(norm, d_from @ d_to))
    if norm < 1e-12:
        return d_from
    return Rotation.from_rotvec(axis / norm * angle * u).apply(d_from)


def solve_line(
    arm: ArmConfig,
    pad_from: np.ndarray,
    pad_to: np.ndarray,
    d_from: np.ndarray,
    d_to: np.ndarray,
    q0: np.ndarray | None,
    step: float = TRAVEL_STEP,
    q0_is_start: bool = False,
) -> JointPath:
    """The pad on the straight line pad_from -> pad_to while the finger turns from d_from to d_to, by IK
    every `step` of path, warm-started from q0 (which is the first sample itself when q0_is_start: the
    arm is there, e.g. in a singular stretched pose where IK converges too slowly). A step whose joints
    turn by more than MAX_JOINT_STEP is halved (up to SUBDIVISIONS times): near a singularity the joints
    move fast but continuously, while a jump to another branch stays a jump however short the step. Raises
    Unreachable when any sample is out of reach or the solution jumps branches (a joint-space move
    between the ends could sweep through the object)."""
    pad_from, pad_to = np.asarray(pad_from, dtype=float), np.asarray(pad_to, dtype=float)
    d_from, d_to = np.asarray(d_from, dtype=float), np.asarray(d_to, dtype=float)
    angle = float(np.arccos(np.clip(d_from @ d_to, -1.0, 1.0)))
    length = max(float(np.linalg.norm(pad_to - pad_from)), TURN_LENGTH * angle)
    u = np.linspace(0.0, 1.0, max(1, int(np.ceil(length / step))) + 1)

    def solve(ui: float, q_prev: np.ndarray | None) -> np.ndarray:
        # no random restarts once on the line: a solution far from the last one is a branch change anyway
        return pad_pose_ik(
            arm,
            pad_from + ui * (pad_to - pad_from),
            _direction_at(d_from, d_to, ui),
            q_prev,
            restarts=8 if q_prev is None else 0,
        )

    us = [0.0]
    qs = [np.asarray(q0, dtype=float) if q0_is_start and q0 is not None else solve(0.0, q0)]
    for ui in u[1:]:
        pending = [float(ui)]  # targets still to reach from us[-1], nearest last
        while pending:
            target = pending[-1]
            q = solve(target, qs[-1])
            if np.max(np.abs(q - qs[-1])) <= MAX_JOINT_STEP:
                us.append(pending.pop())
                qs.append(q)
            elif len(pending) <= SUBDIVISIONS:
                pending.append(0.5 * (us[-1] + target))
            else:
                raise Unreachable(f"the line to {np.round(pad_to, 3).tolist()} crosses an IK branch change")
    return JointPath(np.array(us) * length, np.array(qs))


def solve_ray(arm: ArmConfig, ray: ApproachRay, q0: np.ndarray | None, step: float = PATH_STEP) -> RayPath:
    """IK along the ray from its start, each sample warm-started from the previous one, so that the path
    is continuous in joint space. Raises Unreachable (with the reason) when the start cannot be reached;
    stops early, returning the reachable part, where reach ends further along."""
    q_start = pad_pose_ik(arm, ray.start, ray.direction, q0)
    n = max(1, int(np.ceil(ray.max_travel / step)))
    s_all = np.linspace(0.0, ray.max_travel, n + 1)
    qs = [q_start]
    for s in s_all[1:]:
        try:
            q = pad_pose_ik(arm, ray.point(s), ray.direction, qs[-1])
        except Unreachable:
            break
        if np.max(np.abs(q - qs[-1])) > MAX_JOINT_STEP:  # another branch: the end of continuous reach
            break
        qs.append(q)
    return RayPath(s_all[: len(qs)], np.array(qs), ray)
