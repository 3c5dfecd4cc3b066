"""Section planes (axis-aligned, for 2-D profiles) and the support plane the object stands on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.errors import InputError
from hapticli.meshing.surface import HalfSpace

AXES = "xyz"


@dataclass(frozen=True)
class AxisPlane:
    """The plane `AXES[axis] = offset`, e.g. y = 0 (the planar arm's plane)."""

    axis: int
    offset: float

    @classmethod
    def from_half_space(cls, plane: HalfSpace) -> AxisPlane:
        """The boundary of an axis-aligned half-space ('y=0' or '-y=0' give the same plane)."""
        axis = int(np.argmax(np.abs(plane.normal)))
        if not np.isclose(abs(plane.normal[axis]), 1.0):
            raise InputError(f"a section plane must be axis-aligned (like 'y=0'), got normal {plane.normal}")
        return cls(axis, float(plane.offset * np.sign(plane.normal[axis])))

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
    """What the object rests on: points with normal . x <= offset + band are untouchable by the arm."""

    half_space: HalfSpace
    band: float

    def touchable(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points strictly above the support band."""
        return points @ self.half_space.normal > self.half_space.offset + self.band

    def __str__(self) -> str:
        n, d = self.half_space.normal, self.half_space.offset
        axis = int(np.argmax(np.abs(n)))
        if np.isclose(abs(n[axis]), 1.0):
            plane = f"{'-' if n[axis] < 0 else ''}{AXES[axis]}={d * np.sign(n[axis]):g}"
        else:
            plane = f"{n[0]:g},{n[1]:g},{n[2]:g}.x>={d:g}"
        return f"{plane} (band {self.band:g})"
