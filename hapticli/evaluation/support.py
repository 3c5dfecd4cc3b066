"""Axis-aligned planes: the support plane (the table the object stands on) and section planes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

AXES = "xyz"


@dataclass(frozen=True)
class AxisPlane:
    """The plane `AXES[axis] = offset`, e.g. z = 0 (the table top) or y = 0 (the planar arm's plane)."""

    axis: int
    offset: float

    def __str__(self) -> str:
        return f"{AXES[self.axis]}={self.offset:g}"

    @property
    def normal(self) -> np.ndarray:
        normal = np.zeros(3)
        normal[self.axis] = 1.0
        return normal

    @property
    def origin(self) -> np.ndarray:
        return self.normal * self.offset

    @property
    def in_plane_axes(self) -> tuple[int, int]:
        """The two other axes in ascending order: the (horizontal, vertical) axes of a plot of the section."""
        first, second = (a for a in range(3) if a != self.axis)
        return first, second


@dataclass(frozen=True)
class SupportPlane:
    """What the object rests on: samples with coordinate <= offset + band are untouchable by the arm."""

    plane: AxisPlane
    band: float

    def touchable(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points strictly above the support band."""
        return points[:, self.plane.axis] > self.plane.offset + self.band

    def __str__(self) -> str:
        return f"{self.plane} (band {self.band:g})"
