"""The region an exploration may search: a box on the table that holds the object, and all a planner knows.

The box is in the arm's base frame (metres, the table at z = 0). With `--sim` it defaults to the simulated
object's bounding box grown by a margin and extended down to the table (`Region.around`); on a real arm the
user gives it (`Region.parse`, six comma-separated lengths such as `0.2,-0.1,0,0.4,0.1,0.15` or with units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.config.values import parse_length
from hapticli.errors import InputError

AROUND_MARGIN = 0.03  # m the default region extends beyond the object's bounding box


@dataclass(frozen=True)
class Region:
    """An axis-aligned box, lo (3,) and hi (3,) in metres, base frame; lo < hi on every axis."""

    lo: np.ndarray
    hi: np.ndarray

    @property
    def center(self) -> np.ndarray:
        """(3,) m, the box's centre."""
        return 0.5 * (self.lo + self.hi)

    @property
    def size(self) -> np.ndarray:
        """(3,) m, the box's extent along x, y, z."""
        return self.hi - self.lo

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which of the points (n, 3) lie in the box (n,) bool."""
        p = np.atleast_2d(points)
        return np.all((p >= self.lo) & (p <= self.hi), axis=1)

    def text(self) -> str:
        """The box as `--region` takes it (metres, millimetre precision)."""
        return ",".join(f"{v:.3f}" for v in (*self.lo, *self.hi))

    @classmethod
    def parse(cls, text: str, where: str = "region") -> Region:
        """XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX (each a length: '0.3' metres, '30cm', '300mm'); a one-line
        InputError naming `where` for anything else, a non-finite value, an empty or inverted box, or a
        box whose top is not above the table."""
        parts = [p for p in str(text).split(",")]
        if len(parts) != 6 or any(not p.strip() for p in parts):
            raise InputError(f"{where}: {text!r} is not a box XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX (6 lengths)")
        values = np.array([parse_length(p, where) for p in parts])
        if not np.all(np.isfinite(values)):
            raise InputError(f"{where}: {text!r} holds a value that is not finite")
        return cls.checked(values[:3], values[3:], where)

    @classmethod
    def checked(cls, lo: np.ndarray, hi: np.ndarray, where: str = "region") -> Region:
        """The box lo..hi after the checks parse makes (finite, not empty, above the table)."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"{where}: the box's corners must be finite")
        if np.any(hi <= lo):
            axes = ", ".join("xyz"[i] for i in np.flatnonzero(hi <= lo))
            raise InputError(f"{where}: the box is empty or inverted along {axes} (each max must exceed its min)")
        if hi[2] <= 0.0:
            raise InputError(f"{where}: the box lies below the table (its top z {hi[2]:g} m must be above 0)")
        return cls(lo, hi)

    @classmethod
    def around(cls, mesh_bounds: np.ndarray, margin: float = AROUND_MARGIN) -> Region:
        """The bounding box (2, 3) grown by `margin` on every side, from the table (z = 0) up."""
        bounds = np.asarray(mesh_bounds, dtype=float)
        lo, hi = bounds[0] - margin, bounds[1] + margin
        lo[2] = 0.0
        return cls.checked(lo, hi)
