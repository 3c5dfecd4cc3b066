"""The two kinds of sample every layer passes around: an IMU frame and a joint state, in SI units.

The hardware links make them (hardware/sensor.py, hardware/canopen_bus.py), the simulator's links too; the
recorder writes them, the detector reads them. They live here, below every layer, so that reading or
detecting does not import the hardware drivers for a type.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ImuSample:
    t: float  # session clock (s): the device time mapped onto it (hardware.sample_clock.DeviceClockFit)
    seq: int  # the frame's u16 sequence number (wraps)
    device_time_us: int  # the device's u32 microsecond counter (wraps)
    orientation: np.ndarray  # (4,) xyzw, in the sensor's own earth frame
    linear_acceleration: np.ndarray  # (3,) m/s^2, gravity removed
    gravity: np.ndarray  # (3,) m/s^2
    angular_velocity: np.ndarray  # (3,) rad/s
    calibration: np.ndarray  # (4,) sys, gyro, accel, mag in 0..3


@dataclass(frozen=True)
class JointSample:
    t: float  # session clock (s), when the drives' state arrived
    position: np.ndarray  # (J,) rad
    velocity: np.ndarray  # (J,) rad/s
    statusword: np.ndarray  # (J,) CiA 402 statuswords
