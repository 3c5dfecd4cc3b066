"""A BNO055 in NDOF fusion mode, from the pad's true state to the chip's raw registers.

What the real chip gets wrong, modelled here (all seeded, one child generator per noise source):
- its absolute orientation is in its own earth frame, turned from the robot's base by `yaw_offset` about
  the vertical (the table is level; the recorder and detector do not know the yaw);
- the fusion output wanders: a slowly varying error rotation, an Ornstein-Uhlenbeck process per axis
  with correlation time tau and RMS angle `orientation_noise`, not white noise;
- linear acceleration (gravity removed, sensor body frame) with white noise; the gravity vector (body
  frame, +9.81 along up at rest, as the chip reports it) follows the fused, i.e. noisy, orientation;
- gyro (body frame) from the orientation rate, plus white noise;
- calibration status climbing to 3/3/3/3 during a warm-up after power on;
- datasheet quantisation: quaternion 2^14 LSB, accelerations 100 LSB per m/s^2, gyro 16 LSB per dps,
  int16 saturation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.hardware.bno055_frame import ACCEL_LSB_PER_MS2, GYRO_LSB_PER_DPS, QUAT_LSB, RawRegisters
from hapticli.kinematics.rotations import matrix_quat_xyzw, matrix_rotvec, rotvec_matrix
from hapticli.sim.config import SensorNoiseConfig
from hapticli.sim.world import PadState

GRAVITY = 9.80665  # m/s^2
# fraction of the warm-up after which gyro, accel and mag report level 3 (sys follows the last of them)
_CALIBRATION_FRACTIONS = (0.2, 0.5, 1.0)


@dataclass(frozen=True)
class Bno055Output:
    """The chip's outputs in SI units, before quantisation."""

    orientation: np.ndarray  # (4,) xyzw, sensor body in the sensor's earth frame
    linear_acceleration: np.ndarray  # (3,) m/s^2, body frame
    gravity: np.ndarray  # (3,) m/s^2, body frame
    angular_velocity: np.ndarray  # (3,) rad/s, body frame
    calibration: tuple[int, int, int, int]  # sys, gyro, accel, mag


def earth_from_base(yaw_offset: float) -> np.ndarray:
    """The fixed rotation (3,3) taking base-frame vectors into the sensor's earth frame."""
    return rotvec_matrix(np.array([0.0, 0.0, yaw_offset]))


def _int16(values: np.ndarray) -> tuple[int, ...]:
    """Nearest int16 of each value (halves to even, as round() does), saturating; a NaN or infinite value is
    a simulator bug, not a reading."""
    values = np.asarray(values, dtype=float)
    if not np.isfinite(values).all():
        raise ValueError(f"BNO055 model: non-finite register value in {values.tolist()}")
    return tuple(np.minimum(np.maximum(np.rint(values), -32768), 32767).astype(int).tolist())


def quantise(out: Bno055Output) -> RawRegisters:
    """Datasheet register scalings of the outputs (quaternion as w, x, y, z with w >= 0)."""
    x, y, z, w = out.orientation
    sign = 1.0 if w >= 0 else -1.0
    scaled = np.concatenate(
        [
            np.array([w, x, y, z]) * (sign * QUAT_LSB),
            out.linear_acceleration * ACCEL_LSB_PER_MS2,
            out.gravity * ACCEL_LSB_PER_MS2,
            np.degrees(out.angular_velocity) * GYRO_LSB_PER_DPS,
        ]
    )
    raw = _int16(scaled)  # one rounding call for the frame's 13 registers
    s, g, a, m = out.calibration
    return RawRegisters(
        quaternion=raw[0:4],  # type: ignore[arg-type]
        linear_acceleration=raw[4:7],  # type: ignore[arg-type]
        gravity=raw[7:10],  # type: ignore[arg-type]
        gyro=raw[10:13],  # type: ignore[arg-type]
        calibration=(s << 6) | (g << 4) | (a << 2) | m,
    )


class Bno055Model:
    """Stateful: call output()/registers() with states of non-decreasing time (one sample stream)."""

    def __init__(self, cfg: SensorNoiseConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.earth_from_base = earth_from_base(cfg.yaw_offset)
        self._rng_orientation, self._rng_accel, self._rng_gyro = rng.spawn(3)
        self._sigma_axis = cfg.orientation_noise / np.sqrt(3.0)
        self._drift = self._rng_orientation.normal(0.0, 1.0, 3) * self._sigma_axis  # stationary start
        self._t0: float | None = None
        self._last: tuple[float, np.ndarray] | None = None

    def _wander(self, dt: float) -> np.ndarray:
        """Advance the orientation error (rotation vector, earth frame) by dt seconds."""
        if dt > 0:
            keep = np.exp(-dt / self.cfg.orientation_noise_tau_s)
            kick = self._sigma_axis * np.sqrt(1.0 - keep * keep)
            self._drift = keep * self._drift + kick * self._rng_orientation.normal(0.0, 1.0, 3)
        return self._drift

    def _calibration(self, elapsed: float) -> tuple[int, int, int, int]:
        w = self.cfg.warmup_s
        levels = [3 if w <= 0 else min(3, int(3.0 * elapsed / (f * w))) for f in _CALIBRATION_FRACTIONS]
        gyro, accel, mag = levels
        return (3 if w <= 0 or elapsed >= w else min(levels)), gyro, accel, mag

    def output(self, state: PadState) -> Bno055Output:
        t = state.t
        if self._t0 is None:
            self._t0 = t
        R_true = state.R_sensor  # body -> base
        dt = 0.0 if self._last is None else t - self._last[0]
        if self._last is not None and dt > 0:
            omega = matrix_rotvec(self._last[1].T @ R_true) / dt  # body-frame rate
        else:
            omega = np.zeros(3)
        self._last = (t, R_true)
        fused = rotvec_matrix(self._wander(dt)) @ self.earth_from_base @ R_true  # body -> earth, with error
        accel = R_true.T @ state.linear_acceleration
        return Bno055Output(
            orientation=matrix_quat_xyzw(fused),
            linear_acceleration=accel + self._rng_accel.normal(0.0, self.cfg.accel_noise, 3),
            gravity=fused[2] * GRAVITY,  # fused^T (0, 0, g): "up" in the body frame
            angular_velocity=omega + self._rng_gyro.normal(0.0, self.cfg.gyro_noise, 3),
            calibration=self._calibration(t - self._t0),
        )

    def registers(self, state: PadState) -> RawRegisters:
        return quantise(self.output(state))
