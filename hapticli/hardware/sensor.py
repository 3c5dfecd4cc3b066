"""The fingertip sensor link: BNO055 frames from the Arduino over a serial port, as timed samples.

SensorLink is the small interface the recorder uses; SerialSensorLink reads any URL pyserial accepts
(a real /dev/ttyACM0, the emulated Arduino's pty, socket://...). Device time is mapped onto the session
clock so IMU and joint samples share one time base.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Self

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
from hapticli.hardware.sample_clock import DeviceClockFit
from hapticli.hardware.sequence import SequenceCounts
from hapticli.samples import ImuSample

__all__ = ["FrameStream", "RawRegisters", "SensorLink", "SensorStats", "SerialSensorLink"]


@dataclass(frozen=True)
class SensorStats:
    frames: int  # good frames decoded
    crc_errors: int
    sequence: SequenceCounts  # lost (includes CRC-dropped frames), duplicate, reordered frames, resets

    @property
    def lost(self) -> int:
        return self.sequence.lost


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
            device_s = self._fit.device.seconds(frame.device_time_us)
            self._fit.observe(device_s, arrival)
            samples.append(sample_from_frame(frame, self._fit.to_session(device_s)))
        return samples

    @property
    def stats(self) -> SensorStats:
        d = self._decoder
        return SensorStats(frames=d.frames, crc_errors=d.crc_errors, sequence=d.sequence)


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
