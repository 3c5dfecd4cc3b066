"""Where the simulated pad comes to rest when the finger presses it onto the object or the table.

The pad's face is tested as its centre and RIM_RAYS points on its rim, each cast along the finger's axis:

- flat: the pad tilts by the rotation that lays its face on the plane its centre's axis hits (the surface
  normal there) and its centre moves along the spring's constant-curvature arc (kinematics/spring.py), so
  it shifts sideways as it tilts; the arc shortens until the bent pad lies in that plane (the compression).
  A tilt beyond the spring's max bend is clamped: the pad then rests on its rim, the arm file's
  `sensor.pad_radius` from its centre, and its orientation reports a wrong normal, as a real one would.
  The contact point lies on the tangent plane at the axis hit and must be within EDGE_TOLERANCE of the mesh,
  else the face ends under the pad and the pad cannot lie on it;
- edge: a point of the rim meets the object above that plane (an edge or step under the rim, a groove
  narrower than the pad), or the face does not hold the pad: the rim is held there. Pressed on, the held
  side lifts: the spring bends the face towards it, up to the max bend, and then shortens; the orientation
  reports that bend, not the surface's normal.

The nearest of these as the finger advances wins. A feature narrower than the rim points' spacing can slip
between them. Exact for flat faces; on curved ones the tangent planes pass a little off the facets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
from numba import njit

from hapticli.config.arm import SensorConfig
from hapticli.kinematics.rotations import cross3, dot3, matvec3
from hapticli.kinematics.spring import mount_rotation, pad_pose_kernel, unit_arc_kernel
from hapticli.sim.config import SpringConfig
from hapticli.sim.surface import Surface

_Z = np.array([0.0, 0.0, 1.0])
# How far behind the fingertip the finger's axis is cast: the tip may end up inside the surface after
# an overshoot, and the hit must still be found.
_BACKOFF = 0.02
# A pad settled on the plane of the face its axis hit must land within this of the mesh (m): more, and it
# would rest on the plane's extension beyond the face's edge (no contact). The slack admits the facets of
# curved faces, whose tangent planes pass a little off the neighbouring facets.
EDGE_TOLERANCE = 0.002
# Points on the pad's rim cast with its centre (45 degrees apart: 6 mm for the 8 mm pad).
RIM_RAYS = 8
# Rim points whose hits lie within this of the nearest along the axis stop the pad together (m).
RIM_TIE = 1e-4


@dataclass(frozen=True)
class Rest:
    """How the pressed pad rests: bend (3,) in the fingertip frame, whether the tilt is clamped or the rim
    is on an edge, the spring's arc length (m), the pad centre's offset per metre of arc G (3,), the
    contact point's offset from the pad centre `rim` (3,), the true surface normal (3,), and whether it is
    the object."""

    bend: np.ndarray
    clamped: bool
    on_edge: bool
    arc: float
    G: np.ndarray
    rim: np.ndarray
    normal: np.ndarray
    on_object: bool


def rim_offsets(R_tip: np.ndarray, pad_radius: float) -> np.ndarray:
    """(RIM_RAYS, 3) offsets from the unbent pad's centre to points on its rim, in the base frame: the
    rim's rays start at the fingertip plus each and run along the finger's axis R_tip[:, 2]."""
    a = np.linspace(0.0, 2.0 * np.pi, RIM_RAYS, endpoint=False)
    return pad_radius * (np.outer(np.cos(a), R_tip[:, 0]) + np.outer(np.sin(a), R_tip[:, 1]))


@njit(cache=True)
def _settle_kernel(
    R_tip: np.ndarray,
    p_tip: np.ndarray,
    point: np.ndarray,
    n: np.ndarray,
    max_bend: float,
    pad_radius: float,
    mount: np.ndarray,
    face_axis: np.ndarray,
    length: float,
) -> tuple[np.ndarray, bool, float, np.ndarray, np.ndarray]:
    """PadRest.settle's geometry: the bend that lays the pad on the plane (clamped to max_bend: then it rests
    on its rim, pad_radius from the centre towards the plane), the pad-centre offset per metre of arc G, and
    the arc length that reaches the plane (inf if the pad cannot)."""
    z = R_tip[:, 2].copy()
    theta = math.acos(min(1.0, max(-1.0, dot3(-n, z))))
    axis = cross3(z, -n)
    na = math.sqrt(dot3(axis, axis))
    axis_tip = matvec3(R_tip.T, axis) / na if na > 1e-12 else np.zeros(3)
    clamped = theta > max_bend
    bend = axis_tip * min(theta, max_bend)
    G = matvec3(R_tip, unit_arc_kernel(bend.reshape(1, 3))[0])
    rim = np.zeros(3)
    if clamped:
        R_s, _ = pad_pose_kernel(
            R_tip.reshape(1, 3, 3).copy(), p_tip.reshape(1, 3).copy(), bend.reshape(1, 3), mount, length
        )
        f = matvec3(R_s[0], face_axis)
        e = -n - dot3(-n, f) * f
        rim = pad_radius * e / math.sqrt(dot3(e, e))
    denom = dot3(n, G)
    arc = dot3(n, point - p_tip - rim) / denom if denom < -1e-9 else np.inf
    return bend, clamped, arc, G, rim


class PadRest:
    """The object's surface, the table (z = 0) and the pad on its spring: where a pressed pad rests."""

    def __init__(self, sensor: SensorConfig, spring: SpringConfig, mesh: trimesh.Trimesh) -> None:
        self.sensor = sensor
        self.spring = spring
        self.surface = Surface(mesh)

    def hit(self, origin: np.ndarray, z: np.ndarray, kind: str):
        """First surface along the finger's axis z from just behind `origin` (the tip, or a rim point's
        foot): (distance from `origin`, point, normal, whether it is the object rather than the table).
        `kind` names the ray for the surface's cache of nearby triangles."""
        # far enough for a tilted pad (up to 1.2 L along the axis at 40 degrees) or its rim to reach
        length = _BACKOFF + 2.0 * self.sensor.spring_length + 2.0 * self.sensor.pad_radius
        start = origin - _BACKOFF * z
        best = self.surface.first_hit(start, z, length, kind)
        on_object = best is not None
        if z[2] < 0.0:  # the table top, z = 0, normal +z
            s = -start[2] / z[2]
            if 0.0 <= s <= length and (best is None or s < best[0]):
                best, on_object = (s, start + s * z, _Z.copy()), False
        if best is None:
            return None
        s, point, normal = best
        return s - _BACKOFF, point, normal, on_object

    def settle(self, R_tip: np.ndarray, p_tip: np.ndarray, point: np.ndarray, n: np.ndarray):
        """Bend, clamping, arc length and contact point of the pad pressed onto the plane (point, n)."""
        bend, clamped, arc, G, rim = _settle_kernel(
            R_tip,
            p_tip,
            point,
            n,
            self.sensor.max_bend,
            self.sensor.pad_radius,
            mount_rotation(self.sensor),
            self.sensor.face_axis,
            self.sensor.spring_length,
        )
        return bend, bool(clamped), float(arc), G, rim

    def rest(self, R_tip: np.ndarray, p_tip: np.ndarray) -> tuple[float, Rest | None]:
        """Where the pad comes to rest as the finger advances along its axis, and the gap (m): the arc the
        resting pad needs minus the spring's length (> 0: not touching yet; inf: nothing ahead).

        The pad lies flat on the plane its centre's axis hits, if the settled pad lands on that face. A
        point that one of its rim's rays meets above that plane (or anywhere, if the face does not hold
        the pad) stops the rim first and holds it (on_edge). The nearest of these wins."""
        L, z = self.sensor.spring_length, R_tip[:, 2]
        gap, rest, plane = np.inf, None, None
        axis = self.hit(p_tip, z, "axis")
        if axis is not None:
            _, point, n, on_object = axis
            bend, clamped, arc, G, rim = self.settle(R_tip, p_tip, point, n)
            if not on_object or self.surface.on_surface(p_tip + arc * G + rim, EDGE_TOLERANCE):
                held = max(arc, L - self.spring.max_compression)  # beyond the spring's travel the pad goes in
                gap, rest, plane = arc - L, Rest(bend, clamped, False, held, G, rim, n, on_object), (point, n)
        first: list[tuple[float, np.ndarray, np.ndarray, bool]] = []  # the rim's hits that stop it first
        for k, offset in enumerate(rim_offsets(R_tip, self.sensor.pad_radius)):
            hit = self.hit(p_tip + offset, z, f"rim{k}")
            if (
                hit is None
                or hit[0] - L >= gap
                or (plane is not None and plane[1] @ (hit[1] - plane[0]) <= EDGE_TOLERANCE)
            ):
                continue
            s, _, n, on_object = hit
            if first and s < first[0][0] - RIM_TIE:
                first = []
            if not first or s <= first[0][0] + RIM_TIE:
                first.append((s, offset, n, on_object))
        if first:  # the rim is held at the middle of the points that stop it together (a chord on a face)
            s = min(f[0] for f in first)
            offset = np.mean([f[1] for f in first], axis=0)
            edge = self._on_edge(R_tip, p_tip, s, offset, first[0][2], first[0][3], plane)
            if edge is not None:
                gap, rest = s - L, edge
        return gap, rest

    def _on_edge(
        self,
        R_tip: np.ndarray,
        p_tip: np.ndarray,
        s: float,
        offset: np.ndarray,
        n: np.ndarray,
        on_object: bool,
        plane: tuple[np.ndarray, np.ndarray] | None,
    ) -> Rest | None:
        """The pad held at a point of its rim, `offset` (3,) from the unbent centre and met `s` (m) along the
        axis from the tip, above the `plane` (point, normal) the pad would lie on, if any; None if the
        far side of the unbent rim (the finger moving along its axis) met that plane first.

        As the finger advances, the held side lifts: the spring bends the face towards it, its arc kept at
        its length (a coil bends far more easily than it shortens), until the far side of the rim comes down
        onto the plane or the bend reaches max_bend; then the spring shortens. Held evenly all round
        (offsets cancelling), it only shortens. The contact point stays where the rim was met (the bent
        pad's rim slides a few mm)."""
        L, r, z = self.sensor.spring_length, float(np.linalg.norm(offset)), R_tip[:, 2]
        point = p_tip + offset + s * z
        if plane is not None and plane[1] @ (point - 2.0 * offset - plane[0]) <= 0.0:
            return None  # the unbent pad's far side met the plane no later: the pad lies on it after all
        least = L - self.spring.max_compression
        if r < 1e-9:
            arc = max(s, least)
            return Rest(np.zeros(3), False, True, arc, z, point - p_tip - arc * z, n, on_object)
        u = R_tip.T @ offset / r  # (ux, uy, 0) in the fingertip frame

        def arc_and_rim(theta: float) -> tuple[np.ndarray, np.ndarray]:
            """Fingertip frame: the pad centre per metre of arc bent by theta towards u (3,), and the held
            side's rim point from the centre (3,); the far side's is minus that."""
            c, si = math.cos(theta), math.sin(theta)
            side, along = ((1.0 - c) / theta, si / theta) if theta > 1e-9 else (theta / 2.0, 1.0)
            return side * u + np.array([0.0, 0.0, along]), r * (u * c - np.array([0.0, 0.0, si]))

        def held_beyond(theta: float) -> float:  # > 0: at this bend the held point is deeper than s
            G, rim = arc_and_rim(theta)
            return L * G[2] + rim[2] - s

        top = self.sensor.max_bend
        theta = _falling_root(held_beyond, top)
        if plane is not None:
            q0, n_plane = plane
            n_tip, lift = R_tip.T @ n_plane, float(n_plane @ (p_tip - q0))

            def far_side_clear(theta: float) -> float:  # > 0: the far side of the rim is above the plane
                G, rim = arc_and_rim(theta)  # with the arc that keeps the held point s along the axis
                return float(n_tip @ ((s - rim[2]) / G[2] * G - rim)) + lift

            theta = min(theta, _falling_root(far_side_clear, top))
        G_tip, rim_tip = arc_and_rim(theta)
        arc = max((s - rim_tip[2]) / G_tip[2], least)  # the held side of the rim stays s along the axis
        G = R_tip @ G_tip
        return Rest(
            theta * np.array([-u[1], u[0], 0.0]), theta >= top, True, arc, G, point - p_tip - arc * G, n, on_object
        )


def _falling_root(f, top: float) -> float:
    """Where f, falling on [0, top], crosses zero (0 if f(0) <= 0, top if f(top) > 0): bisection."""
    if f(0.0) <= 0.0:
        return 0.0
    if f(top) > 0.0:
        return top
    lo, hi = 0.0, top
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)
