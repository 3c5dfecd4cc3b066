"""The exploration's belief about the surface: an online GPIS fed with what the rays found.

Its frame and kernel come from the region alone (centre, diameter), so they never change and every ray's
observations are appended to the factor (hapticli.gpis.online). A contact is a value 0 and a gradient (its
normal, the tool's estimate from the pad: RayOutcome.point/normal); a ray that crossed free air, before its
contact or all the way on a miss, adds points along that segment with a small positive value: the surface
is not there. Only the prior mean (a sphere through the contacts so far) is refreshed after each ray.
"""

from __future__ import annotations

import numpy as np

from hapticli.gpis.hyper import Hyper
from hapticli.gpis.model import Frame, SpherePrior, make_kernel
from hapticli.gpis.online import OnlineGPIS
from hapticli.record.explore.space import Space

FREE_VALUE = 0.005  # m: what a free-space point says f is (outside by at least about the pad's half size)
FREE_NOISE = 0.004  # m: its standard deviation (the true distance is unknown, only that it is positive)
FREE_SPACING = 0.012  # m between free-space points along a segment
FREE_GAP = 0.008  # m before a contact where the segment stops counting as free (the pad's size)
MAX_FREE_POINTS = 10  # per segment
MIN_PRIOR_RADIUS = 0.15  # of the region's diameter: the sphere prior before contacts can say better


class Posterior:
    """Contacts and free space observed so far, as an OnlineGPIS in the space's coordinates."""

    def __init__(self, space: Space, hyper: Hyper | None = None) -> None:
        self.space, self.hyper = space, hyper or Hyper()
        centre = 0.5 * (space.lo + space.hi)
        size = float(np.linalg.norm(space.hi - space.lo))
        frame = Frame(centre, size, size)  # normalised region diameter 1: the thin-plate R is its margin
        kernel = make_kernel(self.hyper.kernel, self.hyper.margin, 0.5)
        self.gp = OnlineGPIS(frame, kernel, space.dim)
        self.points = np.empty((0, space.dim))  # contacts (model coordinates, m)
        self.normals = np.empty((0, space.dim))
        self.free = np.empty((0, space.dim))  # free-space points
        self._refresh_prior()

    def add_contact(self, point: np.ndarray, normal: np.ndarray) -> None:
        """A contact at `point` (3,) with outward `normal` (3,), base frame."""
        x = self.space.clip(self.space.to_model(point))
        n = self.space.to_model(normal)
        n /= max(float(np.linalg.norm(n)), 1e-9)
        self.gp.add(x, [0.0], self.hyper.value_noise, x, n, self.hyper.normal_noise)
        self.points, self.normals = np.vstack([self.points, x]), np.vstack([self.normals, n])
        self._refresh_prior()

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

    def _refresh_prior(self) -> None:
        """A sphere through the contacts (centre their mean, radius their mean distance from it), in the
        model's normalised coordinates; before there are any, one at the region's centre."""
        frame = self.gp.frame
        floor = MIN_PRIOR_RADIUS  # the region's normalised diameter is 1
        if len(self.points):
            xn = frame.to_model(self.points)
            centre = xn.mean(axis=0)
            radius = max(float(np.linalg.norm(xn - centre, axis=1).mean()), floor)
        else:
            centre, radius = np.zeros(self.space.dim), floor
        self.gp.set_prior(SpherePrior(centre, radius))
