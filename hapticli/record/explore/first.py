"""The first touches, from the region alone: from above toward its centre, then from its sides.

Nothing is known yet, so each ray crosses the region along a line that an object standing on the table
in the box cannot avoid: the top ray descends (tilted APPROACH_TILT, so that the pad tilts on a flat top)
to the table margin under the box's centre; each side ray enters through the middle of a side face (in
the arm's plane for a planar arm) heading for the centre, tilted down as much, low enough to pass the
centre a little above the table margin, and goes on to the table margin or the opposite face.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.record.explore.aim import Aim
from hapticli.record.explore.space import UP, Space
from hapticli.record.plan import ApproachRay
from hapticli.record.reach import APPROACH_TILT, TABLE_MARGIN, approach_directions

SIDE_LIFT = 0.02  # m above the table margin at which a side ray passes under the region's centre


def _top(space: Space, centre: np.ndarray, top: float, speed: float) -> list[Aim]:
    """Rays from the box's top down to the table margin under its centre, one per tilt direction."""
    aims = []
    for d in approach_directions(UP, space.plane_normal):
        length = (top - TABLE_MARGIN) / -d[2]
        bottom = np.array([centre[0], centre[1], TABLE_MARGIN])
        ray = ApproachRay(bottom - length * d, d, float(length), speed)
        aims.append(Aim(ray, bottom, np.nan, np.nan, "first"))
    return aims


def _sides(space: Space, centre: np.ndarray, top: float, speed: float) -> list[Aim]:
    """Rays through the middle of each side face toward the centre, tilted down."""
    horizontal = [space.axes[0]] if space.dim == 2 else [np.array([1.0, 0, 0]), np.array([0, 1.0, 0])]
    aims = []
    for h in horizontal:
        for sign in (-1.0, 1.0):  # the face nearer the arm's base first
            out = sign * h
            x_face = space.to_model(centre + 10.0 * out)[0]
            half = float(np.linalg.norm(space.to_base(space.clip(x_face[None]))[0] - centre))
            tilt = Rotation.from_rotvec(APPROACH_TILT * np.cross(-out, -UP) / np.linalg.norm(np.cross(out, UP)))
            d = tilt.apply(-out)
            z0 = min(top, TABLE_MARGIN + SIDE_LIFT + half * np.tan(APPROACH_TILT))
            start = centre + half * out
            start[2] = z0
            length = min((z0 - TABLE_MARGIN) / -d[2], 2 * half / np.cos(APPROACH_TILT))
            ray = ApproachRay(start, d, float(length), speed)
            aims.append(Aim(ray, start + half / np.cos(APPROACH_TILT) * d, np.nan, np.nan, "first"))
    return aims


def first_aims(space: Space, speed: float) -> list[list[Aim]]:
    """The first touches: for each (the top, then each side), the rays that would make it, best first."""
    centre = space.to_base(0.5 * (space.lo + space.hi))[0]
    top = float(space.hi[-1])
    return [_top(space, centre, top, speed)] + [[aim] for aim in _sides(space, centre, top, speed)]
