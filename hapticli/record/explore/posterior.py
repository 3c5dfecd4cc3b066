"""The exploration's belief about the surface: an online GPIS fed with what the rays found.

Its frame and kernel come from the region alone (centre, diameter), so they never change and every ray's
observations are appended to the factor (hapticli.gpis.online). A contact is a value 0 and a gradient (its
normal, the tool's estimate from the pad: RayOutcome.point/normal); a ray that crossed free air, before its
contact or all the way on a miss, adds points along that segment with a small positive value: the surface
is not there.

The prior mean is the region itself, shrunk by the margin Region.around leaves (BoxPrior): an object
standing on the table that fills its box. Where no ray has been, the predicted surface is that box's, so
rays go to every side of the region the arm reaches rather than closing the surface right behind the
first contacts (a sphere through a few contacts on one side is a thin shell there, and faces down).
"""

from __future__ import annotations

import numpy as np

from hapticli.gpis.hyper import Hyper
from hapticli.gpis.model import Frame, make_kernel
from hapticli.gpis.online import OnlineGPIS
from hapticli.record.explore.region import AROUND_MARGIN
from hapticli.record.explore.space import Space

FREE_VALUE = 0.005  # m: what a free-space point says f is (outside by at least about the pad's half size)
FREE_NOISE = 0.004  # m: its standard deviation (the true distance is unknown, only that it is positive)
FREE_SPACING = 0.012  # m between free-space points along a segment
FREE_GAP = 0.008  # m before a contact where the segment stops counting as free (the pad's size)
MAX_FREE_POINTS = 10  # per segment
MAX_SHRINK = 0.25  # of the region's size per axis: the prior box is at least half the region


class BoxPrior:
    """The signed distance to an axis-aligned box (normalised coordinates): lo (D,), hi (D,); its last
    axis is up, and the box reaches below the table so that only its sides and top are surface."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.centre, self.half = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def _q(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = x - self.centre
        return np.abs(d) - self.half, np.where(d < 0, -1.0, 1.0)

    def value(self, x: np.ndarray) -> np.ndarray:
        q, _ = self._q(x)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(axis=1), 0.0)

    def grad(self, x: np.ndarray) -> np.ndarray:
        q, sign = self._q(x)
        out = np.maximum(q, 0.0)
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        inside = np.zeros_like(q)
        inside[np.arange(len(q)), q.argmax(axis=1)] = 1.0
        return sign * np.where(norm > 0, out / np.maximum(norm, 1e-12), inside)


class Posterior:
    """Contacts and free space observed so far, as an OnlineGPIS in the space's coordinates."""

    def __init__(self, space: Space, hyper: Hyper | None = None) -> None:
        self.space, self.hyper = space, hyper or Hyper()
        centre = 0.5 * (space.lo + space.hi)
        size = float(np.linalg.norm(space.hi - space.lo))
        frame = Frame(centre, size, size)  # normalised region diameter 1: the thin-plate R is its margin
        kernel = make_kernel(self.hyper.kernel, self.hyper.margin, 0.5)
        shrink = np.minimum(AROUND_MARGIN, MAX_SHRINK * (space.hi - space.lo))
        lo, hi = space.lo + shrink, space.hi - shrink
        lo[-1] = space.lo[-1] - 1.0  # down through the table: no bottom face
        self.gp = OnlineGPIS(frame, kernel, space.dim, BoxPrior(frame.to_model(lo), frame.to_model(hi)))
        self.points = np.empty((0, space.dim))  # contacts (model coordinates, m)
        self.normals = np.empty((0, space.dim))
        self.free = np.empty((0, space.dim))  # free-space points

    def add_contact(self, point: np.ndarray, normal: np.ndarray) -> None:
        """A contact at `point` (3,) with outward `normal` (3,), base frame."""
        x = self.space.clip(self.space.to_model(point))
        n = self.space.to_model(normal)
        n /= max(float(np.linalg.norm(n)), 1e-9)
        self.gp.add(x, [0.0], self.hyper.value_noise, x, n, self.hyper.normal_noise)
        self.points, self.normals = np.vstack([self.points, x]), np.vstack([self.normals, n])

    def add_free(self, start: np.ndarray, end: np.ndarray) -> None:
        """The segment start -> end (3,) each, base frame, crossed in free air (its part in the region)."""
        a, b = self.space.to_model(start)[0], self.space.to_model(end)[0]
        length = float(np.linalg.norm(b - a))
        k = min(MAX_FREE_POINTS, int(length / FREE_SPACING) + 1)
        if length < 1e-3:
            return
        x = a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)
        x = x[self.space.inside(x)]
        if len(x):
            self.gp.add(x, np.full(len(x), FREE_VALUE), FREE_NOISE)
            self.free = np.vstack([self.free, x])

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        """The posterior at model points (m, D): f (m,) in m, and optionally grad f (m, D), var f (m,) m^2."""
        return self.gp(x, grad=grad, var=var)
