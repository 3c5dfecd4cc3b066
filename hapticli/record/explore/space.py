"""The coordinates the exploration's GPIS lives in: the base frame, or a planar arm's plane.

A planar arm touches only the section of the object with its plane (through the base, normal
`arm.plane_normal`), so its posterior is a 2-D profile: coordinates (u, z) with u the horizontal axis in the
plane. Everything the planner computes in the model's coordinates is turned back into base-frame points
and directions for the rays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.record.explore.region import Region

UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Space:
    """Model coordinates x = axes @ p for base-frame points p (the plane passes through the base origin)."""

    axes: np.ndarray  # (D, 3) orthonormal rows: identity (D = 3), or the plane's (u, z) axes (D = 2)
    lo: np.ndarray  # (D,) the region in model coordinates
    hi: np.ndarray  # (D,)
    plane_normal: np.ndarray | None  # (3,) a planar arm's plane normal, None: 3-D

    @property
    def dim(self) -> int:
        return len(self.axes)

    @classmethod
    def of(cls, region: Region, arm: ArmConfig) -> Space:
        """The arm's space over the region; a planar arm's plane must cross the box."""
        if arm.plane_normal is None:
            return cls(np.eye(3), region.lo.copy(), region.hi.copy(), None)
        n = np.asarray(arm.plane_normal, dtype=float)
        u = np.cross(n, UP)
        if np.linalg.norm(u) < 1e-6:
            raise InputError(f"arm '{arm.name}': a planar arm's plane must be vertical to explore it")
        axes = np.vstack([u / np.linalg.norm(u), UP])
        corners = np.array(np.meshgrid(*zip(region.lo, region.hi, strict=True), indexing="ij")).reshape(3, -1).T
        side = corners @ n
        if side.min() > 0 or side.max() < 0:
            raise InputError.naming(f"{{region}}: the box {region.text()} does not cross the plane of arm '{arm.name}'")
        x = corners @ axes.T
        return cls(axes, x.min(axis=0), x.max(axis=0), n)

    def to_model(self, points: np.ndarray) -> np.ndarray:
        """Base-frame points or directions (n, 3) -> model coordinates (n, D)."""
        return np.atleast_2d(points) @ self.axes.T

    def to_base(self, x: np.ndarray) -> np.ndarray:
        """Model coordinates (n, D) -> base-frame points or directions (n, 3) (in the plane)."""
        return np.atleast_2d(x) @ self.axes

    def inside(self, x: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which model points (n, D) lie in the region shrunk by `margin` m (n,) bool."""
        return np.all((x >= self.lo + margin) & (x <= self.hi - margin), axis=1)

    def clip(self, x: np.ndarray) -> np.ndarray:
        """Model points (n, D) moved into the region."""
        return np.clip(x, self.lo, self.hi)
