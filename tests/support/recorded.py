"""Sessions for the detector's tests and benchmarks: rays at known surface points, recorded by the real
recorder on the lock-step bench.

A Ray names a point of an object's surface (object frame: footprint centre at the origin, on the table),
its normal and how far off the normal the finger comes in; as a plan it starts STANDOFF outside the surface
and may travel OVERSHOOT beyond it, like the spread plans `record` makes. record_bench records such a plan
with hapticli.record.benches.record_simulated (the recorder, CANopen and frame decoding of `hapticli record
--sim`; the same seed gives the same session) and keeps, besides the session, the world's full ground truth:
which contacts rested on the pad's rim (a tilt beyond the spring's maximum bend), which a session's markers
do not say. The recorder confirms a contact by the pad staying tilted, so every ray comes in at least 10
degrees off the normal, as its own plans do.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig, load_arm
from hapticli.detection.events import ContactEvent, EventKind
from hapticli.record.benches import record_simulated
from hapticli.record.plan import ApproachRay, Plan
from hapticli.record.reach import OVERSHOOT, STANDOFF
from hapticli.record.settings import RecordSummary
from hapticli.samples import ImuSample, JointSample
from hapticli.session.reader import Session, load_session
from hapticli.sim.bench import SimulatedBench
from hapticli.sim.config import load_sim_config
from hapticli.sim.objects import object_mesh
from hapticli.sim.world import GroundTruthContact


@dataclass(frozen=True)
class Ray:
    """A pad target on the surface (object frame) with the surface normal there, and the finger (= travel)
    direction: minus the normal turned by `tilt_deg` about `tilt_axis`."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    tilt_deg: float
    tilt_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def direction(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        axis = np.asarray(self.tilt_axis, dtype=float)
        return Rotation.from_rotvec(math.radians(self.tilt_deg) * axis / np.linalg.norm(axis)).apply(
            -n / np.linalg.norm(n)
        )

    def approach(self, object_xy: np.ndarray, speed: float) -> ApproachRay:
        """The ray in the base frame, for the object placed at `object_xy` on the table."""
        d = self.direction()
        target = np.asarray(self.point, dtype=float) + np.array([object_xy[0], object_xy[1], 0.0])
        return ApproachRay(target - STANDOFF * d, d, STANDOFF + OVERSHOOT, speed)


def planar_ray(x: float, z: float, normal_deg: float, tilt_deg: float) -> Ray:
    """A ray in the planar arm's x-z plane; the normal's angle is from +z towards +x."""
    a = math.radians(normal_deg)
    return Ray((x, 0.0, z), (math.sin(a), 0.0, math.cos(a)), tilt_deg)


# The stairs (hapticli/sim/objects.py, object frame): treads at z = 0.03 (x -0.075..-0.05) and 0.05
# (-0.05..-0.025), the top at 0.10 (-0.025..0.025), the 45 degree face from (0.025, 0.10) to (0.075, 0.05).
# Tilted both ways, and one beyond the spring's max bend (the pad rests on its rim).
STAIRS_RAYS = (
    planar_ray(-0.0625, 0.03, 0.0, -12.0),  # tilted towards the riser, the pad's rim would meet its edge
    planar_ray(-0.0425, 0.05, 0.0, -15.0),
    planar_ray(-0.015, 0.10, 0.0, 12.0),
    planar_ray(0.01, 0.10, 0.0, -20.0),
    planar_ray(0.05, 0.075, 45.0, -30.0),
    planar_ray(0.0, 0.10, 0.0, 30.0),
    planar_ray(-0.005, 0.10, 0.0, -45.0),  # the pad rests on its rim: clamped, wrong normal
)


def _dent(phi_deg: float, tilt_deg: float) -> Ray:
    """A point of the halfpipe's dent (radius 0.05 about (0, 0.08)), phi from its bottom towards +x."""
    phi = math.radians(phi_deg)
    return planar_ray(0.05 * math.sin(phi), 0.08 - 0.05 * math.cos(phi), -phi_deg, tilt_deg)


# The halfpipe: flat tops at z = 0.08 (|x| 0.05..0.075), the dent between them.
HALFPIPE_RAYS = (
    planar_ray(-0.0625, 0.08, 0.0, 12.0),
    _dent(-40.0, 12.0),
    _dent(-15.0, 12.0),
    _dent(0.0, -12.0),
    _dent(20.0, -15.0),
    _dent(45.0, -12.0),
    planar_ray(0.0625, 0.08, 0.0, -20.0),
)


def surface_rays(object_name: str, count: int, seed: int, max_tilt_deg: float = 25.0) -> tuple[Ray, ...]:
    """Rays at random points of an object's upward or sideways faces, away from its edges, tilted at
    random between 10 degrees and max_tilt_deg: for a 3-D arm."""
    mesh = object_mesh(object_name)
    rng = np.random.default_rng(seed)
    points, faces = trimesh.sample.sample_surface(mesh, 40 * count, seed=seed)
    normals = mesh.face_normals[faces]
    keep = (normals[:, 2] > -0.1) & (points[:, 2] > 0.015)
    keep &= trimesh.proximity.ProximityQuery(mesh).signed_distance(points + 0.006 * normals) < -0.0055
    rays = []
    for p, n in zip(points[keep], normals[keep], strict=True):
        axis = np.cross(n, rng.normal(size=3))
        rays.append(Ray(tuple(p), tuple(n), float(rng.uniform(10.0, max_tilt_deg)), tuple(axis)))
        if len(rays) == count:
            break
    return tuple(rays)


@dataclass
class BenchSession:
    """A recorded bench session: the file, read back, with the world's full ground truth."""

    path: Path
    arm: ArmConfig
    summary: RecordSummary
    truth: list[GroundTruthContact]  # every true contact, with `clamped` (the pad on its rim)
    yaw: float  # rad, the sensor's earth frame about the base's z
    session: Session = field(init=False)

    def __post_init__(self) -> None:
        self.session = load_session(self.path, require=("imu", "joints"))

    def arrays(self) -> dict[str, np.ndarray]:
        """The keyword arguments of detection.batch.detect."""
        imu, joints = self.session.imu, self.session.joints
        return dict(
            t_imu=imu.t,
            orientation=imu.orientation,
            linear_acceleration=imu.linear_acceleration,
            t_joints=joints.t,
            joint_position=joints.position,
            joint_velocity=joints.velocity,
        )

    @functools.cached_property
    def imu(self) -> list[ImuSample]:
        """The IMU samples as the recorder got them (device time: the lock-step sketch counts from 0)."""
        imu = self.session.imu
        device_us = np.round((imu.t - imu.t[0]) * 1e6).astype(int)
        return [
            ImuSample(*row)
            for row in zip(
                imu.t,
                imu.seq.tolist(),
                device_us.tolist(),
                imu.orientation,
                imu.linear_acceleration,
                imu.gravity,
                imu.angular_velocity,
                imu.calibration,
                strict=True,
            )
        ]

    @functools.cached_property
    def joints(self) -> list[JointSample]:
        joints = self.session.joints
        status = np.zeros(len(joints.names), dtype=int)
        return [
            JointSample(t, q, v, status) for t, q, v in zip(joints.t, joints.position, joints.velocity, strict=True)
        ]

    def online(self) -> list[tuple[ContactEvent, float]]:
        """The recorder's live detector events, each with the session time at which the recorder got it."""
        return [
            (
                ContactEvent(
                    EventKind(e.kind.removeprefix("detector_")), e.fields["at"], e.t, e.fields.get("confirmed", False)
                ),
                e.fields["seen"],
            )
            for e in self.session.events
            if e.kind.startswith("detector_")
        ]


def record_bench(
    path: Path,
    seed: int = 0,
    yaw_deg: float = 37.0,
    rays: tuple[Ray, ...] = STAIRS_RAYS,
    object_name: str = "stairs",
    arm_name: str = "planar4",
) -> BenchSession:
    """A session of `rays` on the lock-step bench (the sensor's earth frame turned by yaw_deg) into `path`."""
    arm = load_arm(arm_name)
    overrides = {"object": {"name": object_name}, "sensor": {"yaw_offset_deg": yaw_deg}, "lockstep": True}
    sim = load_sim_config(None, seed=seed, overrides=overrides, arm_defaults=arm.sim_defaults)
    xy = np.asarray(sim.object.position, dtype=float)
    plan = Plan(tuple(r.approach(xy, sim.approach_speed) for r in rays), sim.approach_speed, None, "bench rays")
    benches: list[SimulatedBench] = []
    summary = record_simulated(path, arm, sim, None, plan, during=benches.append)
    if summary.fault is not None:
        raise summary.fault
    return BenchSession(path, arm, summary, benches[0].world.completed_contacts(), sim.sensor.yaw_offset)
