"""The two detection channels and the per-sample geometry they come from.

acceleration: |gravity-compensated linear acceleration| (the BNO055 reports it in its body frame; the
              magnitude needs no frame).
tilt:         the bend angle of the spring: the angle between the sensor's measured orientation, turned
              into the base frame by the earth->base alignment, and its neutral orientation for the current
              arm pose (forward kinematics of the joint angles interpolated to the IMU sample's time).
              Twist about the finger is dropped (kinematics.spring.bend_from_orientation): a coil spring
              does not twist, so twist is only fusion noise.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.kinematics.chain import forward
from hapticli.kinematics.spring import bend_angle, bend_from_orientation, mount_rotation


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
    accel: np.ndarray  # (N,) m/s^2
    tilt: np.ndarray  # (N,) rad


def interpolate_joints(t_joints: np.ndarray, position: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Joint angles (N,J) at times t, linear between joint samples, held at the first/last sample outside
    them (so that the streaming detector, which only has the past, computes the same as the batch)."""
    t_joints = np.asarray(t_joints, dtype=float)
    position = np.asarray(position, dtype=float)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.column_stack([np.interp(t, t_joints, position[:, j]) for j in range(position.shape[1])])


def tip_poses(arm: ArmConfig, q: np.ndarray) -> TipPoses:
    """Forward kinematics for many joint vectors (N,J)."""
    R_tip, p_tip = forward(arm, np.atleast_2d(q))
    return TipPoses(R_tip, p_tip, R_tip @ mount_rotation(arm.sensor))


def sensor_in_base(alignment: Rotation, orientation_xyzw: np.ndarray) -> np.ndarray:
    """Measured sensor orientations (N,4 xyzw, sensor earth frame) as base-frame matrices (N,3,3)."""
    return (alignment * Rotation.from_quat(np.atleast_2d(orientation_xyzw))).as_matrix()


def tilt_angles(arm: ArmConfig, poses: TipPoses, R_sensor_base: np.ndarray) -> np.ndarray:
    """The spring's bend angle (rad) at each sample."""
    return bend_angle(bend_from_orientation(arm.sensor, poses.R_tip, R_sensor_base))


def accel_magnitude(linear_acceleration: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.atleast_2d(linear_acceleration), axis=-1)
