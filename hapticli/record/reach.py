"""What a ray needs to be tried, whoever plans it: approach directions the sensor can take, and reach.

Shared by the mesh-aware spread (`--contacts`, spread.py) and the exploration planner (record/explore/),
so both aim the same way and test reach the same way. A ray meets the surface APPROACH_TILT off minus its
normal: the pad has to tilt to lie flat, which is both what the sensor measures and the detector's
clearest sign of a contact. Reach is tested by inverse kinematics at the ray's start, its expected
contact and the end of its travel (after a cheap distance test), before any arm moves.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import Unreachable
from hapticli.record.path import pad_pose_ik, tip_for_pad
from hapticli.record.plan import ApproachRay

STANDOFF = 0.03  # m from the start of a ray to the surface it aims at
OVERSHOOT = 0.02  # m of travel beyond the expected surface before the move counts as a miss
TABLE_MARGIN = 0.012  # m: lowest contact height, so that the finger stays clear of the table
MAX_DOWNWARD = -0.2  # smallest normal z: faces that look down (undersides) cannot be approached from above
APPROACH_TILT = np.radians(18.0)  # rays meet the surface this far off its normal (max bend is 40 deg)
PLANNING_RESTARTS = 1  # IK restarts per reachability test: most candidates that fail are far out of reach
AZIMUTHS = 6  # tilt directions around a 3-D normal, of which the TRIED most downward ones are tried
TRIED = 3


def approach_directions(n: np.ndarray, plane_normal: np.ndarray | None) -> list[np.ndarray]:
    """Directions (3,) APPROACH_TILT off minus the normal n (3,) (in the arm's plane for a planar arm),
    the most downward first."""
    if plane_normal is not None:
        axes = [plane_normal, -plane_normal]
    else:
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        axes = [np.cos(a) * u + np.sin(a) * w for a in np.linspace(0, 2 * np.pi, AZIMUTHS, endpoint=False)]
    dirs = [Rotation.from_rotvec(APPROACH_TILT * a).apply(-n) for a in axes]
    return sorted(dirs, key=lambda d: d[2])[:TRIED]


class Reach:
    """The arm's reach, for testing many rays: the first joint's position, an upper bound of the tip's
    distance from it, and the mid-range pose every IK test starts from."""

    def __init__(self, arm: ArmConfig) -> None:
        self.arm = arm
        lengths = [np.linalg.norm(j.origin_xyz) for j in arm.joints[1:]] + [np.linalg.norm(arm.tip_xyz)]
        self.shoulder = arm.joints[0].origin_xyz
        self.radius = float(sum(lengths))
        self.q_home = 0.5 * (arm.lower + arm.upper)

    def reaches(self, ray: ApproachRay, target: np.ndarray) -> bool:
        """IK at the start, the expected contact `target` (3,) and the end of travel."""
        arm = self.arm
        for pad in (ray.start, ray.point(ray.max_travel)):
            if np.linalg.norm(tip_for_pad(arm, pad, ray.direction) - self.shoulder) > self.radius:
                return False
        q = self.q_home
        try:
            for pad in (ray.start, target, ray.point(ray.max_travel)):
                q = pad_pose_ik(arm, pad, ray.direction, q, restarts=PLANNING_RESTARTS)
        except Unreachable:
            return False
        return True

    def reaches_from_above(self, ray: ApproachRay, height: float) -> bool:
        """Whether the pad can stand above the ray's start at the travel height, pointing down or along
        the ray: where the travel between rays descends to the start from (hapticli.record.travel)."""
        over = np.array([ray.start[0], ray.start[1], max(height, ray.start[2])])
        for d in (np.array([0.0, 0.0, -1.0]), ray.direction):
            if np.linalg.norm(tip_for_pad(self.arm, over, d) - self.shoulder) > self.radius:
                continue
            try:
                pad_pose_ik(self.arm, over, d, self.q_home, restarts=PLANNING_RESTARTS)
            except Unreachable:
                continue
            return True
        return False
