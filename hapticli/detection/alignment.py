"""The fixed rotation between the BNO055's own earth frame and the robot's base frame.

The fusion output is absolute orientation in an earth frame (gravity up, magnetic/initial heading), whose
yaw relative to the robot nobody measures on a bench. In free air the spring is unbent, so the sensor's
orientation in the base frame is its neutral one from forward kinematics, N_i, and every free-air sample
gives one estimate of the alignment A_i = N_i * M_i^-1 (M_i the measured orientation in the earth frame).
Contacts, swings and fusion glitches make some A_i wrong, so the average is robust: a geodesic median
(Weiszfeld iterations of scipy's weighted Rotation.mean) locates the bulk, samples farther than a few
robust sigmas from it are dropped, and the plain mean of the rest is the estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.detection.thresholds import MAD_TO_SIGMA
from hapticli.errors import InputError

MIN_SAMPLES = 5
OUTLIER_SIGMAS = 3.0
MIN_INLIER_RADIUS = math.radians(0.5)  # never clip tighter than quantisation-level noise


@dataclass(frozen=True)
class Alignment:
    """Earth -> base rotation (base_R_earth), with how well the free-air samples agreed on it."""

    rotation: Rotation
    spread: float  # rad, RMS angle of the inlier estimates about the result
    used: int
    total: int

    def describe(self) -> str:
        """A one-line report for -v."""
        yaw, pitch, roll = np.degrees(self.rotation.as_euler("ZYX"))
        return (
            f"sensor earth -> base: yaw {yaw:.2f} deg, pitch {pitch:.2f} deg, roll {roll:.2f} deg "
            f"(spread {math.degrees(self.spread):.2f} deg over {self.used} of {self.total} free-air samples)"
        )


def estimate_alignment(orientation_earth: np.ndarray, neutral_base: np.ndarray) -> Alignment:
    """Robust average of base_R_earth over samples where the sensor hangs in its neutral pose.

    orientation_earth: (N,4) xyzw measured sensor orientations in the sensor's earth frame.
    neutral_base: (N,3,3) the sensor's neutral orientation in the base frame from forward kinematics.
    """
    q = np.atleast_2d(np.asarray(orientation_earth, dtype=float))
    n = len(q)
    if n < MIN_SAMPLES:
        raise InputError(f"only {n} free-air IMU samples: cannot estimate the sensor's earth -> base rotation")
    per_sample = Rotation.from_matrix(neutral_base) * Rotation.from_quat(q).inv()
    centre = per_sample.mean()
    for _ in range(20):  # Weiszfeld: weights 1/distance converge to the geodesic median
        d = (centre.inv() * per_sample).magnitude()
        nxt = per_sample.mean(weights=1.0 / np.maximum(d, 1e-6))
        step = (centre.inv() * nxt).magnitude()
        centre = nxt
        if step < 1e-7:
            break
    d = (centre.inv() * per_sample).magnitude()
    radius = max(
        float(np.median(d)) + OUTLIER_SIGMAS * MAD_TO_SIGMA * float(np.median(np.abs(d - np.median(d)))),
        MIN_INLIER_RADIUS,
    )
    inliers = per_sample[d <= radius]
    rotation = inliers.mean()
    spread = float(np.sqrt(np.mean((rotation.inv() * inliers).magnitude() ** 2)))
    return Alignment(rotation, spread, len(inliers), n)
