"""One oriented contact per detected make/break interval: point, surface normal, time, confidence.

Normal: the sensor's orientation over the settled part of the contact (samples where the arm rests and
the pad's normal agrees with the contact's robust centre: the impact ringing, the tilting-in and the
release are dropped), averaged as rotations, turned into the base frame; the surface normal is minus the
pad's face direction (kinematics.spring). Point: forward kinematics of the joints interpolated to the make
instant (when the pad touched, before the guarded move's overtravel compressed the spring) plus the spring
bent as the settled orientation says (its lateral shift), kinematics.spring.contact_estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.detection.channels import interpolate_joints, tip_poses
from hapticli.detection.events import ContactInterval
from hapticli.detection.thresholds import MAD_TO_SIGMA
from hapticli.io.contacts import Contacts
from hapticli.kinematics.spring import contact_estimate

MIN_SETTLED = 5  # samples (50 ms at 100 Hz) for full confidence in the averaged orientation
SPREAD_REF = math.radians(3.0)  # settled-normal RMS spread at which confidence halves
INLIER_FLOOR = math.radians(1.5)  # never call fusion-noise-level deviations unsettled
MAX_BEND_MARGIN = math.radians(2.0)  # a bend this close to the spring's maximum means the pad is on its rim
AT_MAX_BEND_FACTOR = 0.25  # confidence factor of such a contact: its normal is the rim's, not the surface's


@dataclass(frozen=True)
class SampleGeometry:
    """What contact estimation needs at each IMU sample."""

    t: np.ndarray  # (N,)
    R_sensor: np.ndarray  # (N,3,3) measured sensor orientation in the base frame
    moving: np.ndarray  # (N,) bool, the arm's joints move


@dataclass(frozen=True)
class ContactEstimate:
    t: float  # make instant
    point: np.ndarray  # (3,) base frame
    normal: np.ndarray  # (3,) unit, outward surface normal, base frame
    bend: float  # rad, spring bend the settled orientation implies
    settled: int  # samples averaged
    spread: float  # rad, RMS angle of the settled samples' normals about the result
    at_max_bend: bool
    confidence: float


def _robust_direction_centre(v: np.ndarray, iterations: int = 20) -> np.ndarray:
    """Geodesic median of unit vectors (Weiszfeld on the sphere, good to well below a degree)."""
    c = v.mean(axis=0)
    c /= np.linalg.norm(c)
    for _ in range(iterations):
        d = np.arccos(np.clip(v @ c, -1.0, 1.0))
        w = 1.0 / np.maximum(d, 1e-6)
        nxt = (w[:, None] * v).sum(axis=0)
        nxt /= np.linalg.norm(nxt)
        if np.arccos(np.clip(nxt @ c, -1.0, 1.0)) < 1e-7:
            return nxt
        c = nxt
    return c


def estimate_contact(
    arm: ArmConfig,
    interval: ContactInterval,
    samples: SampleGeometry,
    joints_t: np.ndarray,
    joints_q: np.ndarray,
) -> ContactEstimate | None:
    """The oriented contact of one interval, or None if it holds no IMU sample."""
    inside = np.flatnonzero((samples.t >= interval.t_make) & (samples.t <= interval.t_break))
    if inside.size == 0:
        return None
    face = np.einsum("nij,j->ni", samples.R_sensor[inside], arm.sensor.face_axis)
    centre = _robust_direction_centre(face)
    d = np.arccos(np.clip(face @ centre, -1.0, 1.0))
    radius = max(float(np.median(d)) + 3.0 * MAD_TO_SIGMA * float(np.median(np.abs(d - np.median(d)))), INLIER_FLOOR)
    settled = inside[d <= radius]
    resting = settled[~samples.moving[settled]]
    if resting.size >= min(MIN_SETTLED, settled.size):
        settled = resting
    orientation = Rotation.from_matrix(samples.R_sensor[settled]).mean().as_matrix()
    poses = tip_poses(arm, interpolate_joints(joints_t, joints_q, np.array([interval.t_make])))
    point, normal, bend = contact_estimate(arm.sensor, poses.R_tip[0], poses.p_tip[0], orientation)
    face_mean = orientation @ arm.sensor.face_axis
    spread = float(np.sqrt(np.mean(np.arccos(np.clip(face[np.isin(inside, settled)] @ face_mean, -1, 1)) ** 2)))
    at_max = bool(bend >= arm.sensor.max_bend - MAX_BEND_MARGIN)
    confidence = (
        min(1.0, settled.size / MIN_SETTLED)
        / (1.0 + (spread / SPREAD_REF) ** 2)
        * (AT_MAX_BEND_FACTOR if at_max else 1.0)
    )
    return ContactEstimate(
        interval.t_make, point, normal, float(bend), int(settled.size), spread, at_max, float(confidence)
    )


def as_contacts(estimates: list[ContactEstimate]) -> Contacts:
    """The io.contacts form (PLY/CSV columns x y z nx ny nz t confidence)."""
    if not estimates:
        return Contacts(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    return Contacts(
        np.array([e.point for e in estimates]),
        np.array([e.normal for e in estimates]),
        np.array([e.t for e in estimates]),
        np.array([e.confidence for e in estimates]),
    )
