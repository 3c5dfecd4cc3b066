"""A scripted bench for the detector: the simulator's own components driven along guarded moves.

It drives the simulated world (hapticli.sim.world: true arm with link-length errors, object, spring pad,
impact ringing) and the BNO055 model (hapticli.sim.sensor_model: earth-frame yaw, wandering fusion error,
accelerometer noise, register quantisation) along guarded moves: transit in joint space, approach along a
ray at a slow speed until the StreamingDetector fires, stop, dwell, retract. Joint states are the drives'
encoder counts. Nothing of the detector is mocked; the scripted motion only stands in for the recorder
(hapticli.record) without its threads and clock, so that the detector's tests and benchmarks/detection.py
score it on the same deterministic sessions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig, load_arm
from hapticli.detection.events import EventKind
from hapticli.detection.streaming import StreamingDetector
from hapticli.hardware.bno055_frame import acceleration_ms2, angular_velocity_rads, quaternion_xyzw
from hapticli.kinematics.chain import Unreachable, forward, inverse
from hapticli.samples import ImuSample, JointSample
from hapticli.sim.config import load_sim_config
from hapticli.sim.objects import object_mesh
from hapticli.sim.sensor_model import Bno055Model, quantise
from hapticli.sim.world import World

DT = 0.001  # s, bench integration step
JOINT_PERIOD = 10  # steps between joint states (100 Hz TPDOs)
IMU_PERIOD = 10  # steps between BNO055 frames (100 Hz), offset by IMU_PHASE steps from the joints
IMU_PHASE = 3
STOP_DELAY = 0.01  # s from the detector firing to the drives decelerating (one TPDO cycle)
STOP_TIME = 0.02  # s of deceleration after a quick stop
DWELL = 0.4  # s
STANDOFF = 0.03  # m before the surface where an approach starts
MAX_TRAVEL = 0.05  # m
PAD_ACCEL = 1.0  # m/s^2: speed ramps of guarded moves (the drives' acceleration limits)
SAFE_HEIGHT = 0.06  # m above the object's top for travel between rays
WARMUP = 3.0  # s at rest in free air for the online detector (the recorder's default): the fusion error
# wanders with a 0.5 s correlation time, a shorter look underestimates it


@dataclass(frozen=True)
class Ray:
    """A pad target on the surface (object frame: footprint centre at the origin, on the table) with the
    surface normal there, and the finger (= travel) direction: minus the normal turned by `tilt_deg`
    about `tilt_axis`."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    tilt_deg: float = 0.0
    tilt_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def direction(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        axis = np.asarray(self.tilt_axis, dtype=float)
        return Rotation.from_rotvec(math.radians(self.tilt_deg) * axis / np.linalg.norm(axis)).apply(
            -n / np.linalg.norm(n)
        )

    def target(self, object_xy: np.ndarray) -> np.ndarray:
        return np.asarray(self.point, dtype=float) + np.array([object_xy[0], object_xy[1], 0.0])


def planar_ray(x: float, z: float, normal_deg: float, tilt_deg: float = 0.0) -> Ray:
    """A ray in the planar arm's x-z plane; the normal's angle is from +z towards +x."""
    a = math.radians(normal_deg)
    return Ray((x, 0.0, z), (math.sin(a), 0.0, math.cos(a)), tilt_deg)


# The stairs (hapticli/sim/objects.py, object frame): treads at z = 0.03 (x -0.075..-0.05) and 0.05
# (-0.05..-0.025), the top at 0.10 (-0.025..0.025), the 45 degree face from (0.025, 0.10) to (0.075, 0.05).
# Head-on rays, tilted ones, one beyond the spring's max bend.
STAIRS_RAYS = (
    planar_ray(-0.0625, 0.03, 0.0),
    planar_ray(-0.0425, 0.05, 0.0, -15.0),
    planar_ray(-0.015, 0.10, 0.0),
    planar_ray(0.01, 0.10, 0.0, -20.0),
    planar_ray(0.05, 0.075, 45.0, -30.0),
    planar_ray(0.0, 0.10, 0.0, 30.0),
    planar_ray(-0.005, 0.10, 0.0, -45.0),  # the pad rests on its rim: clamped, wrong normal
)


def _dent(phi_deg: float, tilt_deg: float = 0.0) -> Ray:
    """A point of the halfpipe's dent (radius 0.05 about (0, 0.08)), phi from its bottom towards +x."""
    phi = math.radians(phi_deg)
    return planar_ray(0.05 * math.sin(phi), 0.08 - 0.05 * math.cos(phi), -phi_deg, tilt_deg)


# The halfpipe: flat tops at z = 0.08 (|x| 0.05..0.075), the dent between them.
HALFPIPE_RAYS = (
    planar_ray(-0.0625, 0.08, 0.0),
    _dent(-40.0),
    _dent(-15.0, 10.0),
    _dent(0.0),
    _dent(20.0, -15.0),
    _dent(45.0),
    planar_ray(0.0625, 0.08, 0.0, -20.0),
)


def surface_rays(object_name: str, count: int, seed: int, max_tilt_deg: float = 25.0) -> tuple[Ray, ...]:
    """Rays at random points of an object's upward or sideways faces, away from its edges, tilted at
    random up to max_tilt_deg: for a 3-D arm."""
    mesh = object_mesh(object_name)
    rng = np.random.default_rng(seed)
    points, faces = trimesh.sample.sample_surface(mesh, 40 * count, seed=seed)
    normals = mesh.face_normals[faces]
    keep = (normals[:, 2] > -0.1) & (points[:, 2] > 0.015)
    keep &= trimesh.proximity.ProximityQuery(mesh).signed_distance(points + 0.006 * normals) < -0.0055
    rays = []
    for p, n in zip(points[keep], normals[keep], strict=True):
        axis = np.cross(n, rng.normal(size=3))
        rays.append(Ray(tuple(p), tuple(n), float(rng.uniform(0.0, max_tilt_deg)), tuple(axis)))
        if len(rays) == count:
            break
    return tuple(rays)


@dataclass
class Recording:
    arm: ArmConfig
    imu: list[ImuSample] = field(default_factory=list)
    joints: list[JointSample] = field(default_factory=list)
    truth: list = field(default_factory=list)  # sim.world.GroundTruthContact
    online: list = field(default_factory=list)  # the bench's StreamingDetector events
    fired: list = field(default_factory=list)  # bench time at which each of them was returned
    skipped: int = 0  # rays out of reach
    yaw: float = 0.0

    def arrays(self) -> dict[str, np.ndarray]:
        return dict(
            t_imu=np.array([s.t for s in self.imu]),
            orientation=np.array([s.orientation for s in self.imu]),
            linear_acceleration=np.array([s.linear_acceleration for s in self.imu]),
            t_joints=np.array([j.t for j in self.joints]),
            joint_position=np.array([j.position for j in self.joints]),
            joint_velocity=np.array([j.velocity for j in self.joints]),
        )


def _pad_ik(arm: ArmConfig, pad: np.ndarray, d: np.ndarray, q0: np.ndarray | None) -> np.ndarray:
    return inverse(arm, pad - arm.sensor.spring_length * d, d, q0)


def _ray_path(arm: ArmConfig, target: np.ndarray, d: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint vectors every millimetre along the ray (s from the start), like the recorder's paths."""
    start = target - STANDOFF * d
    s = np.arange(0.0, MAX_TRAVEL + 1e-9, 0.001)
    qs = [_pad_ik(arm, start, d, q0)]
    for si in s[1:]:
        try:
            qs.append(_pad_ik(arm, start + si * d, d, qs[-1]))
        except Unreachable:
            break  # the rest of the travel is out of reach: the path ends here
    return s[: len(qs)], np.array(qs)


class _Bench:
    def __init__(self, arm: ArmConfig, seed: int, yaw_deg: float, object_name: str) -> None:
        sim = load_sim_config(
            seed=seed,
            # pinned at x = 0.30: this bench's joint-space travel (not the recorder's) clears the object there
            overrides={"object": {"name": object_name, "position": [0.30, 0.0]}, "sensor": {"yaw_offset_deg": yaw_deg}},
        )
        rng = sim.rng()
        world_rng, sensor_rng = rng.spawn(2)
        self.arm = arm
        self.world = World(arm, sim, world_rng)
        self.model = Bno055Model(sim.sensor, sensor_rng)
        self.object_xy = np.asarray(sim.object.position, dtype=float)
        self.safe_z = float(self.world.mesh.bounds[1][2]) + SAFE_HEIGHT
        self.skipped = 0
        self.approach_speed = sim.approach_speed
        self.retract_speed = sim.retract_speed
        self.rec = Recording(arm, yaw=sim.sensor.yaw_offset)
        self.detector = StreamingDetector(arm, warmup=WARMUP)
        self.k = 0
        self.q = np.zeros(arm.dof)
        self.q_prev = np.zeros(arm.dof)

    @property
    def t(self) -> float:
        return self.k * DT

    def tick(self, q: np.ndarray) -> list:
        """Advance one step with the drives' true angles q; returns the detector's events."""
        self.q_prev, self.q = self.q, np.asarray(q, dtype=float)
        self.k += 1
        events = []
        if self.k % JOINT_PERIOD == 0:
            counts = [j.to_counts(a) for j, a in zip(self.arm.joints, self.q, strict=True)]
            pos = np.array([j.to_angle(c) for j, c in zip(self.arm.joints, counts, strict=True)])
            vel = np.round((self.q - self.q_prev) / DT * 651.8986) / 651.8986
            sample = JointSample(self.t, pos, vel, np.full(self.arm.dof, 0x1237))
            self.rec.joints.append(sample)
            events += self.detector.add_joints(sample)
        if self.k % IMU_PERIOD == IMU_PHASE:
            regs = quantise(self.model.output(self.world.step(self.t, self.q)))
            s = ImuSample(
                self.t,
                len(self.rec.imu),
                int(self.t * 1e6),
                quaternion_xyzw(regs),
                acceleration_ms2(regs.linear_acceleration),
                acceleration_ms2(regs.gravity),
                angular_velocity_rads(regs.gyro),
                np.array([3, 3, 3, 3]),
            )
            self.rec.imu.append(s)
            events += self.detector.add_imu(s)
        self.rec.online += events
        self.rec.fired += [self.t] * len(events)
        return events

    def hold(self, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            self.tick(self.q)

    def transit(self, q_goal: np.ndarray, speed: float = 0.8) -> None:
        """Joint-space move with a cosine velocity profile (smooth, sustained arm acceleration)."""
        q0 = self.q.copy()
        T = max(float(np.max(np.abs(q_goal - q0))) / speed, 0.2)
        for i in range(1, round(T / DT) + 1):
            u = 0.5 - 0.5 * math.cos(math.pi * i * DT / T)
            self.tick(q0 + u * (q_goal - q0))

    def travel(self, pad: np.ndarray, d: np.ndarray, speed: float = 0.15) -> None:
        """The pad along a straight line to `pad` (finger turning towards `d` on the way), cosine speed
        profile: Cartesian travel, so that a 3-D arm does not sweep through the object between rays."""
        R, p = forward(self.arm, self.q)
        d0 = R[:, 2]
        p0 = p + self.arm.sensor.spring_length * d0
        n = max(2, int(np.ceil(np.linalg.norm(pad - p0) / 0.005)) + 1)
        turn = Rotation.align_vectors([d], [d0])[0].as_rotvec()
        qs = [self.q]
        for u in np.linspace(0.0, 1.0, n)[1:]:
            qs.append(_pad_ik(self.arm, p0 + u * (pad - p0), Rotation.from_rotvec(u * turn).apply(d0), qs[-1]))
        qs = np.array(qs)
        steps = np.abs(np.diff(qs, axis=0))
        if steps.max() > 0.1:
            raise Unreachable("the inverse kinematics jumps branches along the travel")
        # no joint faster than a transit's (the drives' limits): time from the longest joint path too
        T = max(float(np.linalg.norm(pad - p0)) / speed, float(steps.sum(axis=0).max()) / 0.8, 0.3)
        grid = np.linspace(0.0, 1.0, n)
        for i in range(1, round(T / DT) + 1):
            u = 0.5 - 0.5 * math.cos(math.pi * i * DT / T)
            self.tick(np.array([np.interp(u, grid, qs[:, j]) for j in range(self.arm.dof)]))

    def move_to(self, pad: np.ndarray, d: np.ndarray) -> None:
        """Cartesian travel if inverse kinematics follows the line, else a joint-space transit."""
        try:
            self.travel(pad, d)
        except Unreachable:
            self.transit(_pad_ik(self.arm, pad, d, self.q))

    def _along(self, s_path: np.ndarray, q_path: np.ndarray, s: float) -> np.ndarray:
        return np.array([np.interp(s, s_path, q_path[:, j]) for j in range(self.arm.dof)])

    def guarded(self, ray: Ray) -> None:
        """Approach (speed ramped at PAD_ACCEL) until the detector fires, quick stop, dwell, retract.
        A ray that inverse kinematics cannot reach is skipped before anything moves."""
        d, target = ray.direction(), ray.target(self.object_xy)
        R, p = forward(self.arm, self.q)  # up, over, down: clear of the object
        pad_now = p + self.arm.sensor.spring_length * R[:, 2]
        start = target - STANDOFF * d
        try:
            s_path, q_path = _ray_path(self.arm, target, d, self.q)
            self.move_to(np.array([pad_now[0], pad_now[1], self.safe_z]), R[:, 2])
            self.move_to(np.array([start[0], start[1], self.safe_z]), d)
        except Unreachable:
            self.skipped += 1  # out of reach: go on from wherever the arm is
            return
        self.transit(q_path[0])
        self.hold(0.2)
        s, v, stopping = 0.0, 0.0, None
        while s < s_path[-1] and (stopping is None or v > 0):
            events = self.tick(self._along(s_path, q_path, s))
            if stopping is None and any(e.kind is EventKind.MAKE for e in events):
                stopping = self.t + STOP_DELAY
            if stopping is not None and self.t >= stopping:
                v = max(0.0, v - self.approach_speed * DT / STOP_TIME)
            elif stopping is None:
                v = min(self.approach_speed, v + PAD_ACCEL * DT)
            s += v * DT
        self.hold(DWELL)
        v = 0.0
        while s > 0:
            brake = v * v / (2 * PAD_ACCEL) >= s
            v = max(v - PAD_ACCEL * DT, 1e-4) if brake else min(self.retract_speed, v + PAD_ACCEL * DT)
            s = max(0.0, s - v * DT)
            self.tick(self._along(s_path, q_path, s))
        self.hold(0.2)


def record_bench(
    seed: int = 0,
    yaw_deg: float = 37.0,
    rays: tuple[Ray, ...] = STAIRS_RAYS,
    object_name: str = "stairs",
    arm_name: str = "planar4",
) -> Recording:
    """A whole session on the bench: WARMUP at rest in free air (the online detector's warm-up), then every
    reachable ray."""
    arm = load_arm(arm_name)
    bench = _Bench(arm, seed, yaw_deg, object_name)
    d0 = np.array([0.0, 0.0, -1.0])
    above = rays[0].target(bench.object_xy) if rays else np.array([*bench.object_xy, 0.0])
    bench.q = bench.q_prev = _pad_ik(arm, np.array([above[0], above[1], bench.safe_z]), d0, None)
    bench.hold(WARMUP + 0.2)
    for ray in rays:
        bench.guarded(ray)
    final = bench.detector.finish()
    bench.rec.online += final
    bench.rec.fired += [bench.t] * len(final)
    bench.rec.truth = bench.world.completed_contacts()
    bench.rec.skipped = bench.skipped
    return bench.rec
