"""The IMU samples' times, rebuilt on the sensor's own sample clock and put on the joint states' clock.

Why: an IMU sample's session time is its device time mapped through a fitted offset and drift
(hardware.sample_clock.DeviceClockFit); every refit moves the mapping, so on a busy host the stamps step by
tens of milliseconds at block boundaries and wander by a hundred or more. The BNO055, however, delivers
its fusion output at a fixed rate. Both channels compare the sensor against forward kinematics at the
sample's time, and a make time is only as good as that time: during a 2 rad/s transit move 100 ms of
stamp error is a 10 degree fake tilt and an arm acceleration subtracted at the wrong instant.

So: (1) the samples are put back on a regular grid of FRAME_PERIOD, indexed by the frames' sequence
numbers (hardware.sample_clock.regular_grid: lost frames leave their slots empty, reordered stamps fall
back into place), (2) the grid's one free offset is the shift that makes the measured angular velocity
(gyro, sensor frame) agree best with the one forward kinematics gives from the joint states (the sensor
hangs in its neutral pose in free air; transit moves start and stop sharply, which pins the shift down
to a few milliseconds).
Stamps already regular come back unchanged but for that shift. An IMU without frame sequence numbers (any
other robot's sensor_msgs/Imu, a session converted to a ROS bag) gets its slots from the stamps' own
spacing instead (sample_clock.sample_period, regular_grid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.hardware.sample_clock import FRAME_PERIOD, regular_grid, sample_period
from hapticli.kinematics.chain import forward
from hapticli.kinematics.spring import mount_rotation

MAX_SHIFT = 2.0  # s searched either side of the first stamp's offset (a loaded host maps seconds off)
COARSE_STEP = 0.01  # s
FINE_STEP = 0.0005  # s
MIN_RATE = 0.3  # rad/s of predicted angular speed for a sample to inform the shift
MAX_SAMPLES = 4000  # informative samples used for the shift (evenly thinned)
ROTATION_STEP = 1e-3  # s: finite step of the angular velocity along qdot
# the gyro's rate is the mean over the frame before its time (the rotation since the last frame), so it
# lags the instantaneous rate by half a period
GYRO_DELAY = FRAME_PERIOD / 2


@dataclass(frozen=True)
class Timebase:
    """What rebuilding the IMU times did: stamp steps removed, the shift to the joint clock, and how
    far the stamps were from the rebuilt times (median/max), for -v."""

    steps: int
    shift: float
    deviation_median: float
    deviation_max: float
    informative: int

    def describe(self) -> str:
        return (
            f"IMU times: {self.steps} step(s) of the stamps' mapping removed, shift {1e3 * self.shift:.1f} ms to "
            f"the joint clock from {self.informative} moving sample(s); stamps were off by "
            f"{1e3 * self.deviation_median:.1f} ms median, {1e3 * self.deviation_max:.1f} ms max"
        )


def predicted_body_rate(arm: ArmConfig, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """(N,3) angular velocity of the unbent sensor in its own frame from joint angles and velocities:
    what its gyro reads in free air."""
    q, qdot = np.atleast_2d(position), np.atleast_2d(velocity)
    h = ROTATION_STEP
    mount = mount_rotation(arm.sensor)
    (R1, _), (R0, _), (R, _) = forward(arm, q + h * qdot), forward(arm, q - h * qdot), forward(arm, q)
    N1, N0, N = R1 @ mount, R0 @ mount, R @ mount
    W = np.einsum("nji,njk->nik", N, (N1 - N0) / (2 * h))  # N^T dN/dt = skew(omega_body)
    return np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], axis=1) / 2


def estimate_shift(
    t_grid: np.ndarray, gyro: np.ndarray, t_joints: np.ndarray, body_rate: np.ndarray
) -> tuple[float, int]:
    """The shift s (s) for which gyro(t_grid + s) best matches the predicted rate GYRO_DELAY earlier (the median
    of the vector differences' norms over moving samples), coarse then fine; 0 without motion."""
    pred_at = np.column_stack([np.interp(t_grid, t_joints, body_rate[:, k]) for k in range(3)])
    moving = np.flatnonzero(np.linalg.norm(pred_at, axis=1) > MIN_RATE)
    if len(moving) < 20:
        return 0.0, len(moving)
    idx = moving[:: max(1, len(moving) // MAX_SAMPLES)]
    g = np.asarray(gyro, dtype=float)[idx]

    def cost(s: float) -> float:
        t = t_grid[idx] + s - GYRO_DELAY
        p = np.column_stack([np.interp(t, t_joints, body_rate[:, k]) for k in range(3)])
        return float(np.median(np.linalg.norm(g - p, axis=1)))

    coarse = np.arange(-MAX_SHIFT, MAX_SHIFT + 1e-9, COARSE_STEP)
    best = coarse[int(np.argmin([cost(s) for s in coarse]))]
    fine = np.arange(best - COARSE_STEP, best + COARSE_STEP + 1e-9, FINE_STEP)
    return float(fine[int(np.argmin([cost(s) for s in fine]))]), len(moving)


def rebuild_imu_times(
    t_imu: np.ndarray,
    gyro: np.ndarray,
    t_joints: np.ndarray,
    joint_position: np.ndarray,
    joint_velocity: np.ndarray,
    arm: ArmConfig,
    seq: np.ndarray | None = None,
) -> tuple[np.ndarray, Timebase]:
    """IMU times on the sensor's regular sample clock, shifted onto the joint states' clock (the caller
    re-sorts if reordered frames make them non-monotonic)."""
    grid, steps = regular_grid(t_imu, seq, sample_period(np.asarray(t_imu, float), seq))
    rate = predicted_body_rate(arm, joint_position, joint_velocity)
    # the rebuilt gyro sample at grid time g really happened at g + shift on the joints' clock
    shift, informative = estimate_shift(grid, gyro, np.asarray(t_joints, float), rate)
    t_new = grid + shift
    dev = np.abs(np.asarray(t_imu, float) - t_new)
    return t_new, Timebase(steps, shift, float(np.median(dev)), float(np.max(dev)), informative)
