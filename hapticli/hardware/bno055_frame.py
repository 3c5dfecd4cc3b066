"""The BNO055 serial frame: THE layout definition (the Arduino sketch cites this docstring).

Each frame carries one 100 Hz NDOF fusion sample, little-endian, 33 payload bytes:

    offset size type     field
    0      2    u16      sequence number (wraps 65535 -> 0; gaps = lost frames)
    2      4    u32      device time, microseconds (Arduino micros(), wraps after ~71.6 min)
    6      8    int16x4  quaternion w, x, y, z        (BNO055 regs 0x20..0x27; 1.0 = 2^14 LSB)
    14     6    int16x3  linear acceleration x, y, z  (regs 0x28..0x2D; 1 m/s^2 = 100 LSB)
    20     6    int16x3  gravity x, y, z              (regs 0x2E..0x33; 1 m/s^2 = 100 LSB)
    26     6    int16x3  gyro x, y, z                 (regs 0x14..0x19; 1 dps = 16 LSB)
    32     1    u8       calibration status           (reg 0x35: sys<<6 | gyro<<4 | accel<<2 | mag)
    33     2    u16      CRC-16/CCITT-FALSE over bytes 0..32 (poly 0x1021, init 0xFFFF, no reflection,
                         xorout 0; check value of b"123456789" is 0x29B1), little-endian

The 35 bytes are COBS-encoded (36 bytes; COBS never yields 0x00) and followed by one 0x00 delimiter,
37 bytes on the wire. Every frame has the same encoded length, so a decoder that meets garbage before a
frame (no delimiter in between) recovers the frame from the chunk's last 36 bytes.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass

import numpy as np

from hapticli.hardware.sequence import SequenceCounts, SequenceTracker

PAYLOAD = struct.Struct("<HI4h3h3h3hB")
CRC = struct.Struct("<H")
FRAME_LEN = PAYLOAD.size + CRC.size  # 35 bytes before COBS
ENCODED_LEN = FRAME_LEN + 1  # COBS adds one byte per 254 data bytes
DELIMITER = b"\x00"

QUAT_LSB = float(1 << 14)
ACCEL_LSB_PER_MS2 = 100.0
GYRO_LSB_PER_DPS = 16.0


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected, xorout 0): binascii's CRC-CCITT (in C)
    started from 0xFFFF, the same arithmetic as the sketch's loop."""
    return binascii.crc_hqx(data, 0xFFFF)


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result has no 0x00 bytes (delimiter not included)."""
    out = bytearray([0])
    code_at, code = 0, 1
    for byte in data:
        if byte:
            out.append(byte)
            code += 1
        if not byte or code == 0xFF:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
    out[code_at] = code
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of cobs_encode; ValueError on a malformed block (a zero byte or a code past the end)."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            raise ValueError("malformed COBS block")
        block = data[i + 1 : i + code]
        if 0 in block:
            raise ValueError("zero byte inside a COBS block")
        out += block
        i += code
        if code < 0xFF and i < n:
            out.append(0)
    return bytes(out)


@dataclass(frozen=True)
class RawRegisters:
    """One BNO055 sample as the chip's int16 registers (datasheet register order)."""

    quaternion: tuple[int, int, int, int]  # w, x, y, z
    linear_acceleration: tuple[int, int, int]
    gravity: tuple[int, int, int]
    gyro: tuple[int, int, int]
    calibration: int  # CALIB_STAT byte


@dataclass(frozen=True)
class Frame:
    """A decoded frame, still in device units and device time."""

    seq: int
    device_time_us: int
    registers: RawRegisters


SEQUENCE_MODULUS = 1 << 16  # the sequence number is a u16


def unwrap_sequence(seq: np.ndarray) -> np.ndarray:
    """u16 sequence numbers as a running frame index: each step is taken as the nearest one modulo 2^16
    (a small step back is a reordered frame, not 65535 lost ones)."""
    step = np.diff(np.asarray(seq, np.int64)) % SEQUENCE_MODULUS
    step[step > SEQUENCE_MODULUS // 2] -= SEQUENCE_MODULUS
    return np.concatenate([[0], np.cumsum(step)])


def encode_frame(seq: int, device_time_us: int, regs: RawRegisters) -> bytes:
    """The wire bytes of one frame: COBS(payload + CRC) + 0x00."""
    payload = PAYLOAD.pack(
        seq & 0xFFFF,
        device_time_us & 0xFFFFFFFF,
        *regs.quaternion,
        *regs.linear_acceleration,
        *regs.gravity,
        *regs.gyro,
        regs.calibration & 0xFF,
    )
    return cobs_encode(payload + CRC.pack(crc16_ccitt_false(payload))) + DELIMITER


def _parse(decoded: bytes) -> Frame | None:
    """A frame from a COBS-decoded block, or None if its CRC fails."""
    payload = decoded[: PAYLOAD.size]
    (crc,) = CRC.unpack_from(decoded, PAYLOAD.size)
    if crc16_ccitt_false(payload) != crc:
        return None
    v = PAYLOAD.unpack(payload)
    regs = RawRegisters(
        quaternion=v[2:6], linear_acceleration=v[6:9], gravity=v[9:12], gyro=v[12:15], calibration=v[15]
    )
    return Frame(seq=v[0], device_time_us=v[1], registers=regs)


class FrameDecoder:
    """Streaming decoder: feed it whatever the port returns; it yields whole, CRC-checked frames.

    Counters: `frames` (good), `crc_errors` (right length, CRC failed), `garbage_bytes` (bytes that
    belonged to no frame), `sequence` (lost, duplicate and reordered frames and device resets by the
    sequence numbers, hapticli.hardware.sequence's rule; lost ones include CRC-dropped ones).
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._sequence = SequenceTracker()
        self.frames = 0
        self.crc_errors = 0
        self.garbage_bytes = 0

    @property
    def sequence(self) -> SequenceCounts:
        return self._sequence.counts

    @property
    def lost(self) -> int:
        return self._sequence.counts.lost

    def feed(self, data: bytes) -> list[Frame]:
        self._buffer += data
        frames = []
        while True:
            end = self._buffer.find(0)
            if end < 0:
                break
            chunk = bytes(self._buffer[:end])
            del self._buffer[: end + 1]
            frame = self._chunk(chunk)
            if frame is not None:
                frames.append(frame)
        if len(self._buffer) > 4 * ENCODED_LEN:  # a stream without delimiters: keep only a frame's worth
            self.garbage_bytes += len(self._buffer) - ENCODED_LEN
            del self._buffer[:-ENCODED_LEN]
        return frames

    def _chunk(self, chunk: bytes) -> Frame | None:
        if len(chunk) < ENCODED_LEN:
            self.garbage_bytes += len(chunk)
            return None
        self.garbage_bytes += len(chunk) - ENCODED_LEN
        try:
            decoded = cobs_decode(chunk[-ENCODED_LEN:])
        except ValueError:
            decoded = b""
        if len(decoded) != FRAME_LEN:
            self.garbage_bytes += ENCODED_LEN
            return None
        frame = _parse(decoded)
        if frame is None:
            self.crc_errors += 1
            return None
        self._sequence.add(frame.seq)
        self.frames += 1
        return frame


def quaternion_xyzw(regs: RawRegisters) -> np.ndarray:
    """Unit quaternion (x, y, z, w) from the w, x, y, z registers (2^14 LSB = 1)."""
    w, x, y, z = regs.quaternion
    return np.array([x, y, z, w], dtype=float) / QUAT_LSB


def acceleration_ms2(raw: tuple[int, int, int]) -> np.ndarray:
    """m/s^2 from linear acceleration or gravity registers (100 LSB per m/s^2)."""
    return np.asarray(raw, dtype=float) / ACCEL_LSB_PER_MS2


def angular_velocity_rads(raw: tuple[int, int, int]) -> np.ndarray:
    """rad/s from gyro registers (16 LSB per degree per second)."""
    return np.asarray(raw, dtype=float) * (math.pi / 180.0 / GYRO_LSB_PER_DPS)


def calibration_levels(byte: int) -> np.ndarray:
    """(sys, gyro, accel, mag) calibration levels 0..3 from CALIB_STAT."""
    return np.array([(byte >> 6) & 3, (byte >> 4) & 3, (byte >> 2) & 3, byte & 3], dtype=int)
