"""The two detection channels and the per-sample geometry they come from.

acceleration: |gravity-compensated linear acceleration| (the BNO055 reports it in its body frame), and
              the part of it the arm's own motion does not explain: the pad's kinematic acceleration
              (from the joint velocities the drives report, by forward kinematics, differenced over one
              joint period either side) turned into the sensor frame and subtracted, at the delay (up
              to sensor_delay) that explains the measurement best. The paper's arm
              moved slowly enough to threshold the raw signal; transit moves and stops of a faster arm
              accelerate the pad by metres per second squared, an impact decelerates the pad while the
              arm keeps going. The decisions use the residual, the plot shows both.
tilt:         the bend angle of the spring: the angle between the sensor's measured orientation, turned
              into the base frame by the earth->base alignment, and its neutral orientation for the current
              arm pose (forward kinematics of the joint angles interpolated to the IMU sample's time).
              Twist about the finger is dropped (kinematics.spring.bend_from_orientation): a coil spring
              does not twist, so twist is only fusion noise.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import forward
from hapticli.kinematics.rotations import quat_xyzw_matrix
from hapticli.kinematics.spring import arc_offset, bend_angle, bend_from_orientation, mount_rotation

VELOCITY_STEP = 1e-3  # s: the finite step of the pad velocity's directional derivative along qdot
DELAY_GRID = 0.0025  # s between the candidate sensor delays
MODEL_ERROR = 0.5  # fraction of the arm's own acceleration that its subtraction may leave behind
MAX_JOINT_GAP = 2.5  # joint-state periods: a longer gap leaves the arm's acceleration unknown


@dataclass(frozen=True)
class TipPoses:
    """Fingertip frames from forward kinematics at the IMU sample times, and the sensor's neutral
    orientation there (fingertip rotation times the sensor mount)."""

    R_tip: np.ndarray  # (N,3,3)
    p_tip: np.ndarray  # (N,3)
    neutral: np.ndarray  # (N,3,3) sensor body in the base frame, unbent spring

    @staticmethod
    def concatenate(parts: list[TipPoses]) -> TipPoses:
        return TipPoses(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(TipPoses)))


@dataclass(frozen=True)
class Channels:
    """The detector's inputs at each IMU sample."""

    t: np.ndarray  # (N,) s
    accel: np.ndarray  # (N,) m/s^2, |measured linear acceleration|
    contact_accel: np.ndarray  # (N,) m/s^2, |measured minus the arm's own acceleration|
    tilt: np.ndarray  # (N,) rad
    joint_speed: np.ndarray  # (N,) rad/s, norm of the joint velocities (arm moving or at rest)


def valid_samples(orientation: np.ndarray, linear_acceleration: np.ndarray) -> np.ndarray:
    """IMU samples that carry a fusion output: a BNO055 reports an all-zero quaternion until its fusion
    has started, and a corrupted value must not reach the rotation maths."""
    q = np.ascontiguousarray(np.atleast_2d(np.asarray(orientation, dtype=float)))
    lin = np.ascontiguousarray(np.atleast_2d(np.asarray(linear_acceleration, dtype=float)))
    return _valid_kernel(q, lin)


@njit(cache=True)
def _valid_kernel(q: np.ndarray, lin: np.ndarray) -> np.ndarray:
    """Finite, and a quaternion of unit norm within 5 % (a NaN fails every comparison)."""
    out = np.empty(len(q), dtype=np.bool_)
    for k in range(len(q)):
        finite = np.isfinite(q[k]).all() and np.isfinite(lin[k]).all()
        out[k] = finite and abs(math.sqrt(np.sum(q[k] ** 2)) - 1.0) < 0.05
    return out


def interpolate_joints(t_joints: np.ndarray, position: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Joint angles (N,J) (or any per-sample columns) at times t, linear between joint samples, held at the
    first/last sample outside them (so that the streaming detector, which only has the past, computes the
    same as the batch). np.interp's arithmetic, for all columns at once, as a compiled loop: the stream
    calls this at 100 Hz with a few samples, where numpy's per-call cost is most of the work."""
    x = np.atleast_1d(np.asarray(t, dtype=float))
    return _interpolate_kernel(np.asarray(t_joints, dtype=float), np.asarray(position, dtype=float), x)


@njit(cache=True)
def _interpolate_kernel(xp: np.ndarray, fp: np.ndarray, x: np.ndarray) -> np.ndarray:
    m = len(xp)
    out = np.empty((len(x), fp.shape[1]))
    for k in range(len(x)):
        if m == 1 or x[k] >= xp[m - 1]:
            out[k] = fp[m - 1]
            continue
        j = min(max(np.searchsorted(xp, x[k], side="right") - 1, 0), m - 2)
        x0 = xp[j]
        if x[k] == x0 or x[k] <= xp[0]:
            out[k] = fp[j]
            continue
        for c in range(fp.shape[1]):
            out[k, c] = (fp[j + 1, c] - fp[j, c]) / (xp[j + 1] - x0) * (x[k] - x0) + fp[j, c]
    return out


def tip_poses(arm: ArmConfig, q: np.ndarray) -> TipPoses:
    """Forward kinematics for many joint vectors (N,J)."""
    R_tip, p_tip = forward(arm, np.atleast_2d(q))
    return TipPoses(R_tip, p_tip, R_tip @ mount_rotation(arm.sensor))


def sensor_in_base(alignment: Rotation, orientation_xyzw: np.ndarray) -> np.ndarray:
    """Measured sensor orientations (N,4 xyzw, sensor earth frame) as base-frame matrices (N,3,3)."""
    return alignment.as_matrix() @ quat_xyzw_matrix(np.atleast_2d(orientation_xyzw))


def tilt_angles(arm: ArmConfig, poses: TipPoses, R_sensor_base: np.ndarray) -> np.ndarray:
    """The spring's bend angle (rad) at each sample."""
    return bend_angle(bend_from_orientation(arm.sensor, poses.R_tip, R_sensor_base))


def pad_velocity(arm: ArmConfig, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Velocity (N,3) of the unbent pad's centre in the base frame for joint angles and velocities (N,J):
    a central difference of forward kinematics along qdot (exact to O(step^2), vectorised)."""
    q, qdot = np.atleast_2d(q), np.atleast_2d(qdot)
    h = VELOCITY_STEP
    offset = _unbent_pad(arm.sensor.spring_length)
    R, p = forward(arm, np.concatenate([q + h * qdot, q - h * qdot]))  # one walk for both sides
    n = len(q)
    return (p[:n] - p[n:] + (R[:n] - R[n:]) @ offset) / (2.0 * h)


@functools.lru_cache(maxsize=8)
def _unbent_pad(spring_length: float) -> np.ndarray:
    """The unbent pad centre in the fingertip frame (made once: the stream asks at every joint state)."""
    offset = arc_offset(np.zeros(3), spring_length)
    offset.setflags(write=False)
    return offset


def acceleration_step(arm: ArmConfig) -> float:
    """The half-width of the kinematic acceleration's difference: one joint-state period."""
    return arm.bus.tpdo_period_ms / 1000.0


def arm_acceleration(
    t_joints: np.ndarray, v_pad: np.ndarray, t: np.ndarray, step: float, max_delay: float
) -> np.ndarray:
    """The pad's kinematic acceleration (N,K,3) at times t - delay for K delays in 0..max_delay: pad
    velocities (from the joint samples at t_joints) interpolated at +- step, differenced. Needs joint
    samples up to t + step. The sensor's output may lag the joint states (fusion filtering, frame
    transport); the residual takes the best-matching delay, and a sensor cannot lead the motion."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return _arm_acceleration_kernel(
        np.asarray(t_joints, dtype=float), np.asarray(v_pad, dtype=float), t, _delays(max_delay), step
    )


@njit(cache=True)
def _arm_acceleration_kernel(
    t_joints: np.ndarray, v_pad: np.ndarray, t: np.ndarray, delays: np.ndarray, step: float
) -> np.ndarray:
    tt = (t.reshape(-1, 1) - delays.reshape(1, -1)).ravel()
    v = _interpolate_kernel(t_joints, v_pad, np.concatenate((tt + step, tt - step)))
    a = (v[: len(tt)] - v[len(tt) :]) / (2 * step)
    return a.reshape(len(t), len(delays), 3)


@functools.lru_cache(maxsize=8)
def _delays(max_delay: float) -> np.ndarray:
    """The candidate sensor delays 0..max_delay on DELAY_GRID (made once: the stream asks at 100 Hz)."""
    delays = np.linspace(0.0, max_delay, max(1, int(np.ceil(max_delay / DELAY_GRID))) + 1)
    delays.setflags(write=False)
    return delays


def arm_motion_known(t_joints: np.ndarray, t: np.ndarray, step: float, max_delay: float) -> np.ndarray:
    """(N,) bool: the joint states around each time (the span arm_acceleration differences over) have no
    gap longer than MAX_JOINT_GAP periods. Across a gap (late or lost TPDOs on a busy bus or host) the
    arm's own acceleration is unknown, so no acceleration there can be called a contact's."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return _motion_known_kernel(np.asarray(t_joints, dtype=float), t, step, max_delay)


@njit(cache=True)
def _motion_known_kernel(t_joints: np.ndarray, t: np.ndarray, step: float, max_delay: float) -> np.ndarray:
    last = len(t_joints) - 1
    out = np.ones(len(t), dtype=np.bool_)
    for k in range(len(t)):
        lo = min(max(np.searchsorted(t_joints, t[k] - max_delay - step) - 1, 0), last)
        hi = min(np.searchsorted(t_joints, t[k] + step), last)
        for i in range(lo, hi):
            if t_joints[i + 1] - t_joints[i] > MAX_JOINT_GAP * step:
                out[k] = False
                break
    return out


def contact_acceleration(linear_acceleration: np.ndarray, R_sensor_base: np.ndarray, a_arm: np.ndarray) -> np.ndarray:
    """|measured linear acceleration (sensor frame) - the arm's own acceleration turned into that frame|,
    for the best of the candidate delays of `a_arm` (N,K,3), less what the subtraction itself may be off
    by: MODEL_ERROR of the arm's acceleration (joint states and IMU frames are sampled at different
    instants and smoothed differently, so a drive's step in acceleration leaves a residual of its size)."""
    lin = np.ascontiguousarray(np.atleast_2d(np.asarray(linear_acceleration, dtype=float)))
    R = np.ascontiguousarray(np.reshape(R_sensor_base, (-1, 3, 3)), dtype=float)
    a = np.ascontiguousarray(np.reshape(a_arm, (-1, a_arm.shape[-2], 3)), dtype=float)
    return _contact_acceleration_kernel(lin, R, a)


@njit(cache=True)
def _contact_acceleration_kernel(lin: np.ndarray, R: np.ndarray, a_arm: np.ndarray) -> np.ndarray:
    out = np.empty(len(lin))
    for n in range(len(lin)):
        residual, largest = np.inf, 0.0
        for k in range(a_arm.shape[1]):
            d2 = b2 = 0.0
            for i in range(3):  # the arm's acceleration in the sensor frame: R^T a
                b = R[n, 0, i] * a_arm[n, k, 0] + R[n, 1, i] * a_arm[n, k, 1] + R[n, 2, i] * a_arm[n, k, 2]
                d2 += (lin[n, i] - b) ** 2
                b2 += b * b
            residual, largest = min(residual, math.sqrt(d2)), max(largest, math.sqrt(b2))
        out[n] = max(residual - MODEL_ERROR * largest, 0.0)
    return out


def joint_speed(velocity: np.ndarray) -> np.ndarray:
    """Norm of joint velocity vector(s): the arm rests when this is ~0."""
    return np.linalg.norm(np.atleast_2d(velocity), axis=-1)


def accel_magnitude(linear_acceleration: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.atleast_2d(linear_acceleration), axis=-1)
