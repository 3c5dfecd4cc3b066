"""The first touches, from the region alone: from above toward its centre, then from its sides.

Nothing is known yet, so each ray crosses the region along a line that an object standing on the table
in the box cannot avoid: the top ray descends (tilted APPROACH_TILT, so that the pad tilts on a flat top)
to the table margin under the box's centre; each side ray enters through the middle of a side face
heading for the centre, low above the table (SIDE_LIFT above its margin). On a 6-DOF arm the side ray
runs level, tilted sideways, so that it meets an upright wall as the sensor needs: tilted down, as a
planar arm (which can tilt only in its plane) must, it met low or rounded objects on their tops or
their shoulders, where the pad landed on its rim. Where a level one is out of reach, the 6-DOF arm's
side ray is tilted down too, passing the centre at that height.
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


def _side(space: Space, centre: np.ndarray, top: float, speed: float, out: np.ndarray) -> list[Aim]:
    """The rays through the middle of the side face toward `out` (3,), heading for the centre: horizontal
    and tilted sideways (a 6-DOF arm, each way), then tilted down."""
    x_face = space.to_model(centre + 10.0 * out)[0]
    half = float(np.linalg.norm(space.to_base(space.clip(x_face[None]))[0] - centre))
    low = np.array([centre[0], centre[1], TABLE_MARGIN + SIDE_LIFT])
    aims = []
    if space.plane_normal is None:
        for sign in (-1.0, 1.0):
            d = Rotation.from_rotvec(sign * APPROACH_TILT * UP).apply(-out)
            length = half / np.cos(APPROACH_TILT)
            ray = ApproachRay(low - length * d, d, float(2 * length), speed)
            aims.append(Aim(ray, low, np.nan, np.nan, "first"))
    tilt = Rotation.from_rotvec(APPROACH_TILT * np.cross(-out, -UP) / np.linalg.norm(np.cross(out, UP)))
    d = tilt.apply(-out)
    z0 = min(top, low[2] + half * np.tan(APPROACH_TILT))
    start = centre + half * out
    start[2] = z0
    length = min((z0 - TABLE_MARGIN) / -d[2], 2 * half / np.cos(APPROACH_TILT))
    ray = ApproachRay(start, d, float(length), speed)
    return [*aims, Aim(ray, start + half / np.cos(APPROACH_TILT) * d, np.nan, np.nan, "first")]


def first_aims(space: Space, speed: float) -> list[list[Aim]]:
    """The first touches: for each (the top, then each side, the face nearer the arm's base first), the
    rays that would make it, best first."""
    centre = space.to_base(0.5 * (space.lo + space.hi))[0]
    top = float(space.hi[-1])
    horizontal = [space.axes[0]] if space.dim == 2 else [np.array([1.0, 0, 0]), np.array([0, 1.0, 0])]
    sides = [_side(space, centre, top, speed, sign * h) for h in horizontal for sign in (-1.0, 1.0)]
    return [_top(space, centre, top, speed), *sides]
