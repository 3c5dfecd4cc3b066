"""The simulated bench: an object on the table, the TRUE arm, and the spring-mounted pad touching things.

World.step(t, q) is called for every sensor sample with the drives' true joint angles. It computes the
fingertip pose with the true arm (the nominal arm file with link-length errors, so the recorder's and the
detector's forward kinematics are imperfect, as in the paper), casts the pad's face against the object and
the table, and decides the pad's state:

- free: unbent pad on the spring (after a contact the spring straightens with `release_time_s`);
- contact: the pad pressed onto the object or the table rests flat on a face, on its rim at the max bend,
  or held at its rim by an edge (sim/pad_rest.py). Contact starts (and ends) when the arc the resting pad
  needs equals the spring's length, so a tilted face is touched a little before the finger's axis would
  reach it with a straight spring;
- make: an impact spike in linear acceleration, impact_gain x the approach speed along the normal,
  ringing at ringing_hz and decaying with ringing_decay_s. In free air the acceleration is the pad's own
  motion (second difference of its position), which is small for the slow approach moves.

Ground truth (true contact point, surface normal, make and break times, how the pad rested) is kept per
contact for the session: the point is the nearest point of the mesh for a pad lying on a face, and where
the rim met the object for an edge.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, replace

import numpy as np
import trimesh

from hapticli.config.arm import ArmConfig
from hapticli.errors import ConfigError
from hapticli.kinematics.chain import forward
from hapticli.kinematics.spring import mount_rotation, pad_pose
from hapticli.sim.config import SimConfig
from hapticli.sim.objects import object_mesh, place_on_table
from hapticli.sim.pad_rest import PadRest, Rest

_Z = np.array([0.0, 0.0, 1.0])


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
    contact point and surface normal at make, whether the pad rested on its rim with the tilt clamped at
    max bend, and whether an edge held its rim."""

    t_make: float
    t_break: float
    point: np.ndarray
    normal: np.ndarray
    clamped: bool
    on_edge: bool

    @property
    def on_rim(self) -> bool:
        """The pad rested on its rim, so its tilt is the rim's and not the surface's normal."""
        return self.clamped or self.on_edge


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
    on_edge: bool  # an edge holds the pad's rim: it bends towards the held side
    compression: float  # m, spring shortening along its arc
    contact_point: np.ndarray | None  # true point of contact on the surface
    contact_normal: np.ndarray | None  # true outward surface normal there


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
        self._pad = PadRest(self.sensor, self.spring, self.mesh)
        self._lock = threading.Lock()
        self._contacts: list[GroundTruthContact] = []
        self._t: float | None = None
        self._gap: float | None = None  # arc the settled pad needs minus the spring length (> 0: free)
        self._pos_hist: list[tuple[float, np.ndarray]] = []  # last pad centres, for velocity/acceleration
        self._in_contact = False
        self._impact: tuple[float, float, np.ndarray] | None = None  # (t, peak, direction)
        self._release: tuple[float, np.ndarray] | None = None  # (t_break, bend at break)
        self._last_bend = np.zeros(3)

    # ---------------------------------------------------------------- stepping
    def step(self, t: float, q: np.ndarray) -> PadState:
        """The pad's true state at time t (s, non-decreasing) for the true joint angles q (rad)."""
        R_tip, p_tip = forward(self.true_arm, np.asarray(q, dtype=float))
        L = self.sensor.spring_length
        gap, rest = self._pad.rest(R_tip, p_tip)
        touching = rest if rest is not None and gap <= 0.0 else None
        if touching is not None:
            bend, arc = touching.bend, touching.arc
            R_sensor, _ = pad_pose(self.sensor, R_tip, p_tip, bend)
            position = p_tip + arc * touching.G
            point, n = position + touching.rim, touching.normal
            if not self._in_contact:
                self._make(t, gap, n, point, touching)
            self._last_bend = bend
            self._pos_hist = []  # pressed against the surface: the pad does not move with the arm
            accel = np.zeros(3)
        else:
            if self._in_contact:
                self._break(t, gap)
            bend = self._relaxing_bend(t)
            arc, point, n = L, None, None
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
            in_contact=touching is not None,
            bend=bend,
            clamped=touching is not None and touching.clamped,
            on_edge=touching is not None and touching.on_edge,
            compression=L - arc,
            contact_point=point,
            contact_normal=n,
        )

    def _make(self, t: float, gap: float, n: np.ndarray, point: np.ndarray, rest: Rest) -> None:
        # make instant between the previous and this step, from the gap closing linearly
        t_make = t
        if self._t is not None and self._gap is not None and np.isfinite(self._gap) and self._gap > 0 >= gap:
            t_make = self._t + (t - self._t) * self._gap / (self._gap - gap)
        v = self._velocity()
        speed = max(0.0, float(-(n @ v)))
        self._impact = (t_make, self.spring.impact_gain * speed, n.copy())
        self._release = None
        self._in_contact = True
        if rest.on_object and not rest.on_edge:
            # on a curved (faceted) face the tangent-plane point is a little off: the nearest is the true one
            point = np.asarray(trimesh.proximity.closest_point(self.mesh, point[None, :])[0][0])
        with self._lock:
            self._contacts.append(
                GroundTruthContact(t_make, float("nan"), point.copy(), n.copy(), rest.clamped, rest.on_edge)
            )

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
