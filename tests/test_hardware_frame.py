"""BNO055 frame codec: round trip, resync, split reads, CRC drops, sequence gaps, datasheet scalings."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from hapticli.hardware.bno055_frame import (
    ENCODED_LEN,
    FrameDecoder,
    RawRegisters,
    cobs_decode,
    cobs_encode,
    crc16_ccitt_false,
    encode_frame,
)
from hapticli.hardware.sensor import sample_from_frame

REGS = RawRegisters(
    quaternion=(11585, 0, -11585, 0),
    linear_acceleration=(150, -981, 0),
    gravity=(0, 0, 981),
    gyro=(1440, -16, 0),
    calibration=0b11100100,
)


def test_crc_is_ccitt_false():
    assert crc16_ccitt_false(b"123456789") == 0x29B1  # the catalogue check value of CRC-16/CCITT-FALSE

    def bitwise(data: bytes) -> int:  # the sketch's loop (firmware/hapticli_bno055.ino), bit by bit
        crc = 0xFFFF
        for byte in data:
            crc ^= byte << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        return crc

    rng = np.random.default_rng(4)
    for n in (0, 1, 2, 31, 32, 33, 200):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert crc16_ccitt_false(data) == bitwise(data)


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00", b"\x00\x00", b"\x11\x00\x22", bytes(range(1, 255)), bytes(300), bytes(range(256)) * 2],
)
def test_cobs_round_trip_has_no_zeros(data):
    encoded = cobs_encode(data)
    assert 0 not in encoded
    assert cobs_decode(encoded) == data


def test_frame_round_trip():
    wire = encode_frame(4242, 123_456_789, REGS)
    assert len(wire) == ENCODED_LEN + 1 and wire[-1] == 0 and 0 not in wire[:-1]
    frames = FrameDecoder().feed(wire)
    assert len(frames) == 1
    assert (frames[0].seq, frames[0].device_time_us, frames[0].registers) == (4242, 123_456_789, REGS)


def test_garbage_between_frames_is_skipped():
    rng = random.Random(1)
    stream = b""
    for seq in range(20):
        stream += bytes(rng.randrange(256) for _ in range(rng.randrange(0, 60))) + encode_frame(seq, seq, REGS)
    decoder = FrameDecoder()
    frames = decoder.feed(stream)
    assert [f.seq for f in frames] == list(range(20))
    assert decoder.lost == 0 and decoder.garbage_bytes > 0


def test_frame_split_across_reads():
    stream = b"".join(encode_frame(seq, 10 * seq, REGS) for seq in range(5))
    decoder = FrameDecoder()
    frames = []
    for i in range(0, len(stream), 7):
        frames += decoder.feed(stream[i : i + 7])
    assert [f.seq for f in frames] == [0, 1, 2, 3, 4]


def test_crc_failure_is_dropped_and_counted_as_lost():
    bad = bytearray(cobs_decode(encode_frame(1, 0, REGS)[:-1]))
    bad[10] ^= 0x04
    stream = encode_frame(0, 0, REGS) + cobs_encode(bytes(bad)) + b"\x00" + encode_frame(2, 0, REGS)
    decoder = FrameDecoder()
    assert [f.seq for f in decoder.feed(stream)] == [0, 2]
    assert (decoder.crc_errors, decoder.lost, decoder.frames) == (1, 1, 2)


def test_sequence_gap_counts_lost_frames_across_u16_wrap():
    decoder = FrameDecoder()
    decoder.feed(encode_frame(65533, 0, REGS) + encode_frame(65534, 0, REGS) + encode_frame(2, 0, REGS))
    assert decoder.lost == 3  # 65535, 0 and 1 are missing
    decoder.feed(encode_frame(3, 0, REGS))
    assert decoder.lost == 3


def test_datasheet_scalings():
    (frame,) = FrameDecoder().feed(encode_frame(0, 0, REGS))
    s = sample_from_frame(frame, t=5.0)
    # quaternion w=x... registers (w, x, y, z) = (11585, 0, -11585, 0): 11585 / 2^14 = 0.70709
    np.testing.assert_allclose(s.orientation, [0.0, -11585 / 16384, 0.0, 11585 / 16384])
    assert abs(s.orientation[3] - 0.70709) < 1e-5
    np.testing.assert_allclose(s.linear_acceleration, [1.50, -9.81, 0.0])
    np.testing.assert_allclose(s.gravity, [0.0, 0.0, 9.81])
    np.testing.assert_allclose(s.angular_velocity, [math.pi / 2, -math.pi / 180, 0.0])  # 1440/16 = 90 dps
    np.testing.assert_array_equal(s.calibration, [3, 2, 1, 0])
