"""Approach rays as joint-space paths: inverse kinematics sampled along the straight line of the pad.

The recorder streams these joint vectors as set-points, so the pad moves on the ray's straight line (to
within the sampling step) rather than on whatever curve a joint-space interpolation would take. Solving
the whole ray before moving tells up front whether it can be reached, and how far.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import Unreachable, inverse
from hapticli.record.plan import ApproachRay

PATH_STEP = 0.002  # m between IK samples along a ray: set-point spacing of a guarded move


def tip_for_pad(arm: ArmConfig, pad: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Fingertip position that puts the unbent spring's pad centre at `pad` with the finger along
    `direction` (the spring leaves the tip along the finger, hapticli.kinematics.spring)."""
    return np.asarray(pad, dtype=float) - arm.sensor.spring_length * np.asarray(direction, dtype=float)


def pad_pose_ik(arm: ArmConfig, pad: np.ndarray, direction: np.ndarray, q0: np.ndarray | None,
                restarts: int = 8) -> np.ndarray:
    """Joint angles that put the pad at `pad` with the finger along `direction`; raises Unreachable.
    `restarts`: random starts after q0 and mid-range (fewer: faster failures, more missed solutions)."""
    return inverse(arm, tip_for_pad(arm, pad, direction), direction, q0, restarts=restarts)


@dataclass(frozen=True)
class RayPath:
    """A ray solved into joint space: arc lengths s (K,) from the start and joint vectors q (K,J)."""

    ray: ApproachRay
    s: np.ndarray
    q: np.ndarray

    @property
    def complete(self) -> bool:
        """True when the whole max travel is reachable; otherwise the path ends where reach ends."""
        return bool(self.s[-1] >= self.ray.max_travel - 1e-9)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def index_at(self, s: float) -> int:
        """Index of the last sample at or before arc length s."""
        return int(np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 1))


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
        # a jump to another IK branch would swing the arm through the object: treat it as the end of reach
        if np.max(np.abs(q - qs[-1])) > 0.2:
            break
        qs.append(q)
    return RayPath(ray, s_all[: len(qs)], np.array(qs))
