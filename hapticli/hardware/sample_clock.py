"""An IMU sample's time, decided here and nowhere else, at each of the three stages it goes through.

1. At arrival (a SensorLink): the device stamps every frame with its u32 microsecond counter (DeviceTime
   unwraps it, the one place that does); DeviceClockFit maps it onto the session clock (offset and drift
   fitted to the lower envelope of the arrival delays). That is ImuSample.t, what the session stores.
2. In the live detector: every refit of that mapping steps the stamps, and a stamp stepping back would hold
   a contact open, so the StreamingDetector times samples on a FrameClock, which never goes back.
3. Over a whole session (the batch detector): the BNO055 delivers its fusion output at a fixed rate, so the
   samples go back onto a regular grid of FRAME_PERIOD indexed by their sequence numbers (regular_grid);
   detection/timebase.py then shifts that grid onto the joint states' clock (which needs the arm).
"""

from __future__ import annotations

from collections import deque
from typing import Protocol

import numpy as np

from hapticli.hardware.bno055_frame import SEQUENCE_MODULUS, unwrap_sequence
from hapticli.samples import ImuSample

FRAME_PERIOD = 0.01  # s: the BNO055's NDOF fusion output rate is 100 Hz
DEVICE_US_MODULUS = 1 << 32  # the frames' device time is a u32 microsecond counter
MAX_SLEW = 0.2  # of a frame period per sample: after a step back the frame clock meets the stamps at 0.2 s/s
STEP_TOLERANCE = 0.25  # of a period: a spacing further off than this is a step of the stamps' mapping


class HostClock(Protocol):
    def now(self) -> float: ...


class DeviceTime:
    """Seconds since the device started, from its u32 microsecond counter, which wraps every 71.6 min: a
    step back by more than half the counter's range is a wrap."""

    def __init__(self) -> None:
        self._wraps = 0
        self._last: int | None = None

    def seconds(self, device_time_us: int) -> float:
        us = int(device_time_us)
        if self._last is not None and us < self._last and self._last - us > DEVICE_US_MODULUS // 2:
            self._wraps += 1
        self._last = us
        return (self._wraps * DEVICE_US_MODULUS + us) * 1e-6


class DeviceClockFit:
    """Device time -> session time: offset and drift fitted to the lower envelope of arrival delays.

    USB delivers a frame some latency after the device stamped it, and the latency only ever adds, so
    the smallest (arrival - device time) in each block of `block_s` device seconds is the best evidence of
    the true offset. The drift is the slope of the lower envelope of the last `blocks` block minima
    (least squares, refitted to the points on or below the line), bounded by MAX_DRIFT: a crystal drifts tens
    of ppm, and an unbounded slope turns a loaded host's late minima into seconds of error. The offset puts
    that line through the lowest minimum, so no frame is mapped to before it was sent. Until two blocks are
    complete the running minimum (drift 0) is used. Batches of frames read at once share one arrival time;
    only the newest of them lies near the envelope, which is all the minimum needs.
    """

    MAX_DRIFT = 2e-4  # 200 ppm: four times a typical crystal's tolerance

    def __init__(self, block_s: float = 1.0, blocks: int = 60) -> None:
        self.block_s = block_s
        self._minima: deque[tuple[float, float]] = deque(maxlen=blocks)
        self._block_start: float | None = None
        self._block_min: tuple[float, float] | None = None
        self._offset = 0.0
        self._drift = 0.0
        self._ref = 0.0
        self.device = DeviceTime()

    def observe(self, device_s: float, arrival: float) -> None:
        delay = arrival - device_s
        if self._block_start is None:
            self._block_start, self._ref = device_s, device_s
        if device_s - self._block_start >= self.block_s and self._block_min is not None:
            self._minima.append(self._block_min)
            self._block_start, self._block_min = device_s, None
            if len(self._minima) >= 2:  # refit on complete blocks only: a block just begun has a poor minimum
                d = np.array([p[0] for p in self._minima]) - self._ref
                o = np.array([p[1] for p in self._minima])
                self._drift = _envelope_slope(d, o, self.MAX_DRIFT)
                self._offset = float(np.min(o - self._drift * d))
        if self._block_min is None or delay < self._block_min[1]:
            self._block_min = (device_s, delay)
        if len(self._minima) < 2:
            self._offset = min(p[1] for p in [*self._minima, self._block_min])

    def to_session(self, device_s: float) -> float:
        return float(device_s + self._offset + self._drift * (device_s - self._ref))


def _envelope_slope(d: np.ndarray, o: np.ndarray, bound: float) -> float:
    """Slope of the lower envelope of (d, o): least squares, refitted to the points on or below the line."""
    keep = np.ones(len(d), dtype=bool)
    slope = 0.0
    for _ in range(4):
        if keep.sum() < 2 or np.ptp(d[keep]) <= 0:
            break
        slope, intercept = np.polyfit(d[keep], o[keep], 1)
        below = o <= slope * d + intercept
        if below.sum() < 2 or np.array_equal(below, keep):
            break
        keep = below
    return float(np.clip(slope, -bound, bound))


class FrameClock:
    """IMU sample times that never step back: the stamp, but at least the previous time plus (1 - MAX_SLEW)
    frame periods per sequence number since the previous sample.

    With the host `clock` the stamps are not needed at all: device time plus the smallest (arrival -
    device time) seen so far, the lower envelope of the transport latency (no drift fit, so no refit
    steps; a device crystal's drift of tens of ppm is a millisecond in a minute)."""

    def __init__(self, clock: HostClock | None = None) -> None:
        self.clock = clock
        self._last_seq: int | None = None
        self._t = -np.inf
        self._offset = np.inf
        self._device = DeviceTime()

    def time(self, sample: ImuSample) -> float:
        t_stamp = float(sample.t)
        if self.clock is not None:
            device = self._device.seconds(sample.device_time_us)
            self._offset = min(self._offset, self.clock.now() - device)
            t_stamp = device + self._offset
        if self._last_seq is None:
            self._t = t_stamp
        else:
            step = (int(sample.seq) - self._last_seq) % SEQUENCE_MODULUS
            step = step - SEQUENCE_MODULUS if step > SEQUENCE_MODULUS // 2 else step
            self._t = max(t_stamp, self._t + (1.0 - MAX_SLEW) * FRAME_PERIOD * max(step, 1))
        self._last_seq = int(sample.seq)
        return self._t


def sample_period(t: np.ndarray, seq: np.ndarray | None) -> float:
    """An IMU's sample period: the BNO055's with frame sequence numbers, else the stamps' median spacing
    (another robot's sensor_msgs/Imu, which has no frame counter and its own rate)."""
    if seq is not None or len(t) < 2:
        return FRAME_PERIOD
    spacing = float(np.median(np.diff(t)))
    return spacing if spacing > 0 else FRAME_PERIOD


def regular_grid(t: np.ndarray, seq: np.ndarray | None = None, period: float = FRAME_PERIOD) -> tuple[np.ndarray, int]:
    """Sample times on a regular grid from the first stamp, one period per frame of the sequence numbers
    (without them, the slots the stamps' spacing gives: a gap of k periods holds k - 1 lost samples, at
    least one slot per sample), and the number of stamp steps that this removes."""
    t = np.asarray(t, dtype=float)
    if seq is None:
        index = np.concatenate([[0], np.cumsum(np.maximum(1, np.rint(np.diff(t) / period)))]).astype(np.int64)
    else:
        index = unwrap_sequence(seq)
    grid = t[0] + period * index
    steps = int(np.count_nonzero(np.abs(np.diff(t) - np.diff(grid)) > STEP_TOLERANCE * period))
    return grid, steps
