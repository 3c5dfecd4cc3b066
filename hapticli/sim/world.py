"""The simulated bench: an object on the table, the TRUE arm, and the spring-mounted pad touching things.

World.step(t, q) is called for every sensor sample with the drives' true joint angles. It computes the
fingertip pose with the true arm (the nominal arm file with link-length errors, so the recorder's and the
detector's forward kinematics are imperfect, as in the paper), casts the finger's axis against the object
and the table, and decides the pad's state:

- free: unbent pad on the spring (after a contact the spring straightens with `release_time_s`);
- contact: the pad tilts by the rotation that lays its face flat on the surface (the surface normal at
  the hit) and its centre moves along the spring's constant-curvature arc (kinematics/spring.py), i.e. it
  shifts sideways as it tilts; the spring's arc length shortens until the bent pad lies in the surface's
  tangent plane (the compression). Contact starts (and ends) when that arc equals the spring's length,
  so a tilted face is touched a little before the finger's axis would reach it with a straight spring.
  A tilt beyond the spring's max bend is clamped: the pad then rests on its rim, the arm file's
  `sensor.pad_radius` from its centre, and its orientation reports a wrong normal, as a real one would;
- make: an impact spike in linear acceleration, impact_gain x the approach speed along the normal,
  ringing at ringing_hz and decaying with ringing_decay_s. In free air the acceleration is the pad's own
  motion (second difference of its position), which is small for the slow approach moves.

Only the finger's axis is tested against the mesh (a contact where only the pad's rim overlaps an edge is
missed), and the contact point lies on the local tangent plane at the axis hit (within EDGE_TOLERANCE of
the mesh, else there is no contact): both are cheap and exact for flat faces; the ground truth's point is
the nearest point of the mesh. Ground truth (true contact point, surface normal, make and break times)
is kept per contact for the session.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace

import numpy as np
import trimesh
from numba import njit

from hapticli.config.arm import ArmConfig
from hapticli.errors import ConfigError
from hapticli.kinematics.chain import forward
from hapticli.kinematics.rotations import cross3, dot3, matvec3
from hapticli.kinematics.spring import mount_rotation, pad_pose, pad_pose_kernel, unit_arc_kernel
from hapticli.sim.config import SimConfig
from hapticli.sim.objects import object_mesh, place_on_table
from hapticli.sim.surface import Surface

_Z = np.array([0.0, 0.0, 1.0])
# How far behind the fingertip the finger's axis is cast: the tip may end up inside the surface after
# an overshoot, and the hit must still be found.
_BACKOFF = 0.02
# A pad settled on the plane of the face its axis hit must land within this of the mesh (m): more, and it
# would rest on the plane's extension beyond the face's edge (no contact). The slack admits the facets of
# curved faces, whose tangent planes pass a little off the neighbouring facets.
EDGE_TOLERANCE = 0.002


def object_in_base(sim: SimConfig) -> trimesh.Trimesh:
    """The sim file's object placed on the table in the robot's base frame (what World touches; also what
    a planner may look at before the bench runs)."""
    o = sim.object
    return place_on_table(object_mesh(o.name, o.longest_side), o.position, o.yaw)


def perturbed_arm(arm: ArmConfig, std: float, rng: np.random.Generator) -> ArmConfig:
    """The arm with every non-zero joint origin and the tip offset lengthened by N(0, std) metres along
    their own direction: the true arm behind a nominal arm file."""

    def stretch(v: np.ndarray) -> np.ndarray:
        n = float(np.linalg.norm(v))
        e = float(rng.normal(0.0, std)) if std > 0 else 0.0
        return v if n == 0.0 else v * (1.0 + e / n)

    joints = tuple(replace(j, origin_xyz=stretch(j.origin_xyz)) for j in arm.joints)
    return replace(arm, joints=joints, tip_xyz=stretch(arm.tip_xyz))


@dataclass(frozen=True)
class GroundTruthContact:
    """One contact as it really happened: make/break times (break NaN while still touching), the true
    contact point and surface normal at make, and whether the pad rested on its rim (tilt clamped)."""

    t_make: float
    t_break: float
    point: np.ndarray
    normal: np.ndarray
    clamped: bool


@dataclass(frozen=True)
class PadState:
    """The true state of the sensor pad at one instant, in the robot's base frame."""

    t: float
    tip_R: np.ndarray  # (3,3) true fingertip frame
    tip_position: np.ndarray  # (3,) true fingertip origin
    R_sensor: np.ndarray  # (3,3) sensor body frame
    position: np.ndarray  # (3,) pad centre
    linear_acceleration: np.ndarray  # (3,) m/s^2, gravity excluded
    in_contact: bool
    bend: np.ndarray  # (3,) bend rotation in the fingertip frame (kinematics/spring.py)
    clamped: bool  # the needed tilt exceeded the spring's max bend
    compression: float  # m, spring shortening along its arc
    contact_point: np.ndarray | None  # true point of contact on the surface
    contact_normal: np.ndarray | None  # true outward surface normal there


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
    """World._settle's geometry: the bend that lays the pad on the plane (clamped to max_bend: then it rests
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


class World:
    """Object + table + true arm + spring pad. Not thread-safe for stepping (one caller, the emulated
    Arduino's thread); completed_contacts() may be called from another thread."""

    def __init__(
        self, arm: ArmConfig, sim: SimConfig, rng: np.random.Generator, mesh: trimesh.Trimesh | None = None
    ) -> None:
        """`rng` draws the true arm's link errors; `mesh` (base frame) replaces sim.object if given."""
        neutral_face = mount_rotation(arm.sensor) @ arm.sensor.face_axis
        if neutral_face @ _Z < 1.0 - 1e-6:
            raise ConfigError(
                f"arm '{arm.name}': the simulator needs the pad's face along the finger (+z of the tip) "
                f"in the neutral pose; sensor.mount_rpy/face_axis give {np.round(neutral_face, 3).tolist()}"
            )
        self.nominal_arm = arm
        self.true_arm = perturbed_arm(arm, sim.link_length_error_std, rng)
        self.sensor = arm.sensor
        self.spring = sim.spring
        self.mesh = object_in_base(sim) if mesh is None else mesh  # base frame: the reference.stl
        self._surface = Surface(self.mesh)
        self._lock = threading.Lock()
        self._contacts: list[GroundTruthContact] = []
        self._t: float | None = None
        self._gap: float | None = None  # arc the settled pad needs minus the spring length (> 0: free)
        self._pos_hist: list[tuple[float, np.ndarray]] = []  # last pad centres, for velocity/acceleration
        self._in_contact = False
        self._impact: tuple[float, float, np.ndarray] | None = None  # (t, peak, direction)
        self._release: tuple[float, np.ndarray] | None = None  # (t_break, bend at break)
        self._last_bend = np.zeros(3)

    # ---------------------------------------------------------------- geometry
    def _hit(self, p_tip: np.ndarray, z: np.ndarray):
        """First surface along the finger's axis from just behind the tip: (distance from the tip, point,
        normal, whether it is the object rather than the table)."""
        # far enough for a tilted pad (up to 1.2 L along the axis at 40 degrees) or its rim to reach
        length = _BACKOFF + 2.0 * self.sensor.spring_length + 2.0 * self.sensor.pad_radius
        origin = p_tip - _BACKOFF * z
        best = self._surface.first_hit(origin, z, length)
        on_object = best is not None
        if z[2] < 0.0:  # the table top, z = 0, normal +z
            s = -origin[2] / z[2]
            if 0.0 <= s <= length and (best is None or s < best[0]):
                best, on_object = (s, origin + s * z, _Z.copy()), False
        if best is None:
            return None
        s, point, normal = best
        return s - _BACKOFF, point, normal, on_object

    def _settle(self, R_tip: np.ndarray, p_tip: np.ndarray, point: np.ndarray, n: np.ndarray):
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

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, q: np.ndarray) -> PadState:
        """The pad's true state at time t (s, non-decreasing) for the true joint angles q (rad)."""
        R_tip, p_tip = forward(self.true_arm, np.asarray(q, dtype=float))
        L = self.sensor.spring_length
        hit = self._hit(p_tip, R_tip[:, 2])
        gap, contact = np.inf, None
        if hit is not None:
            bend, clamped, arc, G, rim = self._settle(R_tip, p_tip, hit[1], hit[2])
            gap = arc - L  # > 0: even the settled (tilted) pad on its unshortened spring does not reach
            arc = max(arc, L - self.spring.max_compression)
            on = not hit[3] or self._surface.on_surface(p_tip + arc * G + rim, EDGE_TOLERANCE)
            if gap <= 0.0 and on:
                contact = (bend, clamped, arc, G, rim, hit[2])
        if contact is not None:
            bend, clamped, arc, G, rim, n = contact
            on_object = bool(hit[3])  # type: ignore[index]
            R_sensor, _ = pad_pose(self.sensor, R_tip, p_tip, bend)
            position = p_tip + arc * G
            point = position + rim
            if not self._in_contact:
                self._make(t, gap, n, point, clamped, on_object)
            self._last_bend = bend
            self._pos_hist = []  # pressed against the surface: the pad does not move with the arm
            accel = np.zeros(3)
        else:
            if self._in_contact:
                self._break(t, gap)
            bend = self._relaxing_bend(t)
            clamped, arc, point, n = False, L, None, None
            R_sensor, position = pad_pose(self.sensor, R_tip, p_tip, bend)
            accel = self._acceleration(t, position)
        accel = accel + self._ringing(t)
        self._t, self._gap = t, gap
        return PadState(
            t=t,
            tip_R=R_tip,
            tip_position=p_tip,
            R_sensor=R_sensor,
            position=position,
            linear_acceleration=accel,
            in_contact=contact is not None,
            bend=bend,
            clamped=clamped,
            compression=L - arc,
            contact_point=point,
            contact_normal=n,
        )

    def _make(self, t: float, gap: float, n: np.ndarray, point: np.ndarray, clamped: bool, on_object: bool) -> None:
        # make instant between the previous and this step, from the gap closing linearly
        t_make = t
        if self._t is not None and self._gap is not None and np.isfinite(self._gap) and self._gap > 0 >= gap:
            t_make = self._t + (t - self._t) * self._gap / (self._gap - gap)
        v = self._velocity()
        speed = max(0.0, float(-(n @ v)))
        self._impact = (t_make, self.spring.impact_gain * speed, n.copy())
        self._release = None
        self._in_contact = True
        if on_object:  # on a curved (faceted) face the tangent-plane point is a little off: the nearest
            point = np.asarray(trimesh.proximity.closest_point(self.mesh, point[None, :])[0][0])  # true one
        with self._lock:
            self._contacts.append(GroundTruthContact(t_make, float("nan"), point.copy(), n.copy(), clamped))

    def _break(self, t: float, gap: float) -> None:
        # break instant from the gap opening linearly (the step's time if the pad slid off the face)
        t_break = t
        if self._t is not None and self._gap is not None and np.isfinite(gap) and self._gap <= 0 < gap:
            t_break = self._t + (t - self._t) * -self._gap / (gap - self._gap)
        self._in_contact = False
        with self._lock:
            last = self._contacts[-1]
            self._contacts[-1] = replace(last, t_break=t_break)
        self._release = (t_break, self._last_bend)

    def _relaxing_bend(self, t: float) -> np.ndarray:
        if self._release is None:
            return np.zeros(3)
        t0, b0 = self._release
        return b0 * np.exp(-(t - t0) / self.spring.release_time_s)

    def _velocity(self) -> np.ndarray:
        """Velocity of the free pad over the last step (the approach speed at make)."""
        h = self._pos_hist
        if len(h) < 2 or h[-1][0] <= h[-2][0]:
            return np.zeros(3)
        return (h[-1][1] - h[-2][1]) / (h[-1][0] - h[-2][0])

    def _acceleration(self, t: float, position: np.ndarray) -> np.ndarray:
        """Second difference of the pad centre over the last three steps (zero until there are three)."""
        if self._pos_hist and t <= self._pos_hist[-1][0]:
            self._pos_hist[-1] = (t, position.copy())
        else:
            self._pos_hist = [*self._pos_hist[-2:], (t, position.copy())]
        if len(self._pos_hist) < 3:
            return np.zeros(3)
        (t0, p0), (t1, p1), (t2, p2) = self._pos_hist
        v1 = (p1 - p0) / (t1 - t0)
        v2 = (p2 - p1) / (t2 - t1)
        return (v2 - v1) / (0.5 * (t2 - t0))

    def _ringing(self, t: float) -> np.ndarray:
        if self._impact is None:
            return np.zeros(3)
        t0, peak, direction = self._impact
        dt = t - t0
        if dt < 0 or dt > 10 * self.spring.ringing_decay_s:
            return np.zeros(3)
        decay = np.exp(-dt / self.spring.ringing_decay_s)
        return peak * decay * np.cos(2 * np.pi * self.spring.ringing_hz * dt) * direction

    def completed_contacts(self) -> list[GroundTruthContact]:
        """Ground truth of every contact so far (the last one has t_break NaN while still touching)."""
        with self._lock:
            return list(self._contacts)
