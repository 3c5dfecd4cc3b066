"""The exploration's belief about the surface: an online GPIS fed with what the rays found.

Its frame and kernel come from the region alone (centre, diameter), so they never change and every ray's
observations are appended to the factor (hapticli.gpis.online). A contact is a value 0 and a gradient (its
normal, the tool's estimate from the pad: RayOutcome.point/normal); a ray that crossed free air, before its
contact or on a miss all the way (up to a make the pad did not confirm: RayOutcome.free_segment), adds
points along that segment with a small positive value: the surface is not there.

The prior mean is a sphere about the region's centre through the contacts so far (SpherePrior: radius
their mean distance from that centre, at least MIN_PRIOR_RADIUS of the region), refreshed after each
contact: it only changes the weights, not the factor. Centred on the region rather than on the contacts
(as the reconstruction's is), it keeps the predicted object as large as the contacts say on the sides
no ray has reached yet, instead of closing the surface right behind the first contacts.
"""

from __future__ import annotations

import numpy as np

from hapticli.gpis.hyper import Hyper
from hapticli.gpis.model import Frame, SpherePrior, make_kernel
from hapticli.gpis.online import OnlineGPIS
from hapticli.record.explore.space import Space

# m: what a free-space point says f is: the pad (8 mm in radius) passed there without touching, so the surface
# is at least about that far; the clearances of acquisition.py must stay below it
FREE_VALUE = 0.01
FREE_NOISE = 0.005  # m: its standard deviation (the true distance is unknown, only that it is not small)
FREE_SPACING = 0.012  # m between free-space points along a segment
FREE_GAP = 0.008  # m before a contact where the segment stops counting as free (the pad's size)
MAX_FREE_POINTS = 10  # per segment
MIN_PRIOR_RADIUS = 0.15  # of the region's diameter: the smallest sphere prior (one or two contacts)


class Posterior:
    """Contacts and free space observed so far, as an OnlineGPIS in the space's coordinates."""

    def __init__(self, space: Space, hyper: Hyper | None = None) -> None:
        self.space, self.hyper = space, hyper or Hyper()
        centre = 0.5 * (space.lo + space.hi)
        size = float(np.linalg.norm(space.hi - space.lo))
        frame = Frame(centre, size, size)  # normalised region diameter 1: the thin-plate R is its margin
        kernel = make_kernel(self.hyper.kernel, self.hyper.margin, 0.5)
        self.gp = OnlineGPIS(frame, kernel, space.dim, SpherePrior(np.zeros(space.dim), MIN_PRIOR_RADIUS))
        self.points = np.empty((0, space.dim))  # contacts (model coordinates, m)
        self.free = np.empty((0, space.dim))  # free-space points

    def add_contact(self, point: np.ndarray, normal: np.ndarray, normal_noise: float | None = None) -> None:
        """A contact at `point` (3,) with outward `normal` (3,), base frame, its normal held to `normal_noise`
        per component (None: the hyperparameters')."""
        x = self.space.clip(self.space.to_model(point))
        n = self.space.to_model(normal)
        n /= max(float(np.linalg.norm(n)), 1e-9)
        noise = self.hyper.normal_noise if normal_noise is None else normal_noise
        self.gp.add(x, [0.0], self.hyper.value_noise, x, n, noise)
        self.points = np.vstack([self.points, x])
        xn = self.gp.frame.to_model(self.points)  # normalised: the region's centre is 0, its diameter 1
        radius = max(float(np.linalg.norm(xn, axis=1).mean()), MIN_PRIOR_RADIUS)
        self.gp.set_prior(SpherePrior(np.zeros(self.space.dim), radius))

    def add_free(self, start: np.ndarray, end: np.ndarray) -> None:
        """The segment start -> end (3,) each, base frame, crossed in free air: points along its part in
        the region, FREE_SPACING apart and as far from free-space points already known (each one more
        observation to factorise, so a segment over known free air adds none)."""
        a, b = self.space.to_model(start)[0], self.space.to_model(end)[0]
        length = float(np.linalg.norm(b - a))
        if length < 1e-3:
            return
        k = min(MAX_FREE_POINTS, int(length / FREE_SPACING) + 1)
        x = a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)
        x = x[self.space.inside(x)]
        if len(self.free) and len(x):
            d2 = ((x[:, None, :] - self.free[None, :, :]) ** 2).sum(axis=2)
            x = x[d2.min(axis=1) > FREE_SPACING**2]
        if len(x):
            self.gp.add(x, np.full(len(x), FREE_VALUE), FREE_NOISE)
            self.free = np.vstack([self.free, x])

    def __call__(self, x: np.ndarray, grad: bool = False, var: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
        """The posterior at model points (m, D): f (m,) in m, and optionally grad f (m, D), var f (m,) m^2."""
        return self.gp(x, grad=grad, var=var)
