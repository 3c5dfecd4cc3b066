"""Detection thresholds and their derivation from a session's own free-air noise.

Why robust statistics: a session is mostly free-air motion, but contacts, impacts and transit moves
contaminate any sample set we can pick before detecting. Median/MAD with iterative clipping ignores
that minority, so the thresholds follow the sensor's real noise instead of a hand-tuned constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from hapticli.errors import InputError

MAD_TO_SIGMA = 1.4826  # MAD of a normal distribution times this is its standard deviation

# Multiples of the robust noise sigma above the free-air median (make > break gives the hysteresis).
ACCEL_MAKE_SIGMAS = 10.0
TILT_MAKE_SIGMAS = 8.0
TILT_BREAK_SIGMAS = 4.0
# Floors, so that a very clean (or quantised-to-constant) channel cannot give a zero threshold.
MIN_ACCEL_MAKE = 1.0  # m/s^2: above what the subtraction of the arm's own fast moves leaves
MIN_TILT_MAKE = math.radians(4.0)  # the BNO055's fused orientation is good to a degree or two
MIN_TILT_BREAK = math.radians(2.0)


@dataclass(frozen=True)
class Thresholds:
    """What the contact state machine compares against; all times in seconds, angles in radians.

    accel_make:   |gravity-compensated linear acceleration| above which an impact (make) is declared.
    tilt_make:    tilt from the neutral pose above which a contact is declared.
    tilt_break:   tilt below which the contact is considered released (hysteresis: < tilt_make).
    min_duration: a contact must be held this long in total (tilted, or resting after an impact), else
                  it was chatter or a bump.
    break_hold:   the contact must stay released this long before break is declared.
    onset_window: how far back from the trigger the make instant may be placed (the rising edge).
    still_speed:  joint speed (rad/s, norm over the joints) below which the arm counts as at rest.
    spike_max:    an impact is a spike: the acceleration must fall below accel_make within this time
                  (a transit move's sustained acceleration does not).
    stop_window:  after an impact the arm must come to rest within this time (the guarded move stops).
    sensor_delay: largest lag of the sensor's acceleration output behind the joint states over which the
                  arm's own acceleration is matched before the rest counts as contact acceleration.
    """

    accel_make: float = 3.0
    tilt_make: float = math.radians(6.0)
    tilt_break: float = math.radians(3.0)
    min_duration: float = 0.08
    break_hold: float = 0.03
    onset_window: float = 0.1
    still_speed: float = 0.01
    spike_max: float = 0.1
    stop_window: float = 0.2
    sensor_delay: float = 0.02

    def validated(self, max_bend: float | None = None) -> Thresholds:
        """Return self, or raise InputError naming the first value that makes no sense."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise InputError(f"threshold {f.name} must be a finite number, got {value}")
        if self.accel_make <= 0:
            raise InputError(f"acceleration threshold must be positive, got {self.accel_make} m/s^2")
        if self.tilt_break <= 0:
            raise InputError(f"break tilt threshold must be positive, got {math.degrees(self.tilt_break):g} deg")
        if self.tilt_make <= self.tilt_break:
            raise InputError(
                f"make tilt threshold ({math.degrees(self.tilt_make):g} deg) must be above the break "
                f"threshold ({math.degrees(self.tilt_break):g} deg)"
            )
        if max_bend is not None and self.tilt_make >= max_bend:
            raise InputError(
                f"make tilt threshold ({math.degrees(self.tilt_make):g} deg) must be below the spring's "
                f"maximum bend ({math.degrees(max_bend):g} deg)"
            )
        for name in (
            "min_duration",
            "break_hold",
            "onset_window",
            "still_speed",
            "spike_max",
            "stop_window",
            "sensor_delay",
        ):
            if getattr(self, name) < 0:
                raise InputError(f"{name.replace('_', ' ')} must not be negative, got {getattr(self, name)}")
        return self

    def with_overrides(self, **values: float | None) -> Thresholds:
        """A copy with every value that is not None replaced (CLI options that were given)."""
        return replace(self, **{k: v for k, v in values.items() if v is not None})


@dataclass(frozen=True)
class NoiseLevel:
    """Robust location and spread of one channel over its free-air samples."""

    median: float
    sigma: float
    count: int


def robust_noise(values: np.ndarray, clip_sigmas: float = 3.0, iterations: int = 5) -> NoiseLevel:
    """Median and MAD-sigma after iteratively dropping samples far above the median (contacts, spikes).

    Only the upper tail is clipped: both channels are magnitudes, contacts only ever raise them.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise InputError("no free-air samples to estimate the sensor noise from")
    keep = v
    for _ in range(iterations):
        med = float(np.median(keep))
        sigma = MAD_TO_SIGMA * float(np.median(np.abs(keep - med)))
        nxt = v[v <= med + clip_sigmas * max(sigma, 1e-12)]
        if nxt.size == keep.size or nxt.size < 3:
            break
        keep = nxt
    med = float(np.median(keep))
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(keep - med)))
    return NoiseLevel(med, sigma, int(keep.size))


def thresholds_from_noise(accel: NoiseLevel, tilt: NoiseLevel, base: Thresholds | None = None) -> Thresholds:
    """Thresholds at fixed multiples of the free-air noise (timing values kept from `base`)."""
    base = base or Thresholds()
    tilt_break = max(tilt.median + TILT_BREAK_SIGMAS * tilt.sigma, MIN_TILT_BREAK)
    tilt_make = max(tilt.median + TILT_MAKE_SIGMAS * tilt.sigma, MIN_TILT_MAKE, 1.5 * tilt_break)
    return replace(
        base,
        accel_make=max(accel.median + ACCEL_MAKE_SIGMAS * accel.sigma, MIN_ACCEL_MAKE),
        tilt_make=tilt_make,
        tilt_break=tilt_break,
    )
