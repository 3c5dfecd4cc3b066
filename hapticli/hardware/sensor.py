"""The fingertip sensor link: BNO055 frames from the Arduino over a serial port, as timed samples.

SensorLink is the small interface the recorder uses; SerialSensorLink reads any URL pyserial accepts
(a real /dev/ttyACM0, the emulated Arduino's pty, socket://...). Device time is mapped onto the session
clock so IMU and joint samples share one time base.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass
from typing import Self

import numpy as np
import serial

from hapticli.errors import HardwareError
from hapticli.hardware import one_line
from hapticli.hardware.bno055_frame import (
    Frame,
    FrameDecoder,
    RawRegisters,
    acceleration_ms2,
    angular_velocity_rads,
    calibration_levels,
    quaternion_xyzw,
)
from hapticli.hardware.clock import Clock

__all__ = [
    "DeviceClockFit",
    "FrameStream",
    "ImuSample",
    "RawRegisters",
    "SensorLink",
    "SensorStats",
    "SerialSensorLink",
]


@dataclass(frozen=True)
class ImuSample:
    t: float  # session clock (s)
    seq: int
    device_time_us: int
    orientation: np.ndarray  # (4,) xyzw, in the sensor's own earth frame
    linear_acceleration: np.ndarray  # (3,) m/s^2, gravity removed
    gravity: np.ndarray  # (3,) m/s^2
    angular_velocity: np.ndarray  # (3,) rad/s
    calibration: np.ndarray  # (4,) sys, gyro, accel, mag in 0..3


@dataclass(frozen=True)
class SensorStats:
    frames: int  # good frames decoded
    lost: int  # missing sequence numbers (includes CRC-dropped frames)
    crc_errors: int


class SensorLink(ABC):
    """A stream of IMU samples from the fingertip."""

    @abstractmethod
    def read(self, timeout: float) -> list[ImuSample]:
        """Samples that arrived since the last call, waiting up to `timeout` wall seconds for one."""

    @property
    @abstractmethod
    def stats(self) -> SensorStats: ...

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
        self._wraps = 0
        self._last_raw: int | None = None

    def device_seconds(self, device_time_us: int) -> float:
        """Unwrapped device time (s) from the u32 microsecond counter."""
        if self._last_raw is not None and device_time_us < self._last_raw and self._last_raw - device_time_us > 1 << 31:
            self._wraps += 1
        self._last_raw = device_time_us
        return (self._wraps * (1 << 32) + device_time_us) * 1e-6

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


def sample_from_frame(frame: Frame, t: float) -> ImuSample:
    """An ImuSample in SI units from a decoded frame (datasheet scalings)."""
    regs = frame.registers
    return ImuSample(
        t=t,
        seq=frame.seq,
        device_time_us=frame.device_time_us,
        orientation=quaternion_xyzw(regs),
        linear_acceleration=acceleration_ms2(regs.linear_acceleration),
        gravity=acceleration_ms2(regs.gravity),
        angular_velocity=angular_velocity_rads(regs.gyro),
        calibration=calibration_levels(regs.calibration),
    )


class FrameStream:
    """Bytes off the line -> timed samples: frame decoding, lost-frame counting and device-time mapping,
    for every link that carries the Arduino's frames (a serial port, the lock-step simulator)."""

    def __init__(self) -> None:
        self._decoder = FrameDecoder()
        self._fit = DeviceClockFit()

    def feed(self, data: bytes, arrival: float) -> list[ImuSample]:
        """The samples completed by `data`, which arrived at session time `arrival`."""
        samples = []
        for frame in self._decoder.feed(data):
            device_s = self._fit.device_seconds(frame.device_time_us)
            self._fit.observe(device_s, arrival)
            samples.append(sample_from_frame(frame, self._fit.to_session(device_s)))
        return samples

    @property
    def stats(self) -> SensorStats:
        d = self._decoder
        return SensorStats(frames=d.frames, lost=d.lost, crc_errors=d.crc_errors)


# Longest single blocking read: read(timeout) loops over these rather than changing the port's timeout,
# which pyserial applies by reconfiguring the port on every change.
_POLL_S = 0.01


class SerialSensorLink(SensorLink):
    """BNO055 frames over pyserial: COBS + CRC-16 decoding, lost-frame counting, device-time mapping."""

    def __init__(self, port_url: str, baudrate: int, clock: Clock) -> None:
        self.port_url = port_url
        self.clock = clock
        self._stream = FrameStream()
        try:
            self._port = serial.serial_for_url(port_url, baudrate=baudrate, timeout=_POLL_S, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise HardwareError(f"sensor port {port_url}: cannot open ({one_line(exc)})") from None

    def read(self, timeout: float) -> list[ImuSample]:
        deadline = time.monotonic() + timeout
        samples: list[ImuSample] = []
        while True:
            try:
                data = self._port.read(1)
                waiting = self._port.in_waiting
                if waiting:
                    data += self._port.read(waiting)
            except (serial.SerialException, OSError) as exc:
                raise HardwareError(f"sensor port {self.port_url}: connection lost ({one_line(exc)})") from None
            samples += self._stream.feed(data, self.clock.now())
            if samples or time.monotonic() >= deadline:
                return samples

    @property
    def stats(self) -> SensorStats:
        return self._stream.stats

    def close(self) -> None:
        self._port.close()
