"""Lost, duplicate and reordered sensor frames and device resets, counted by one rule live and offline
(issue 18's case 10): the recorder's frame decoder and a session's summary give the same numbers.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hapticli.hardware.bno055_frame import FrameDecoder, RawRegisters, encode_frame
from hapticli.session.reader import load_session
from hapticli.session.summary import summarize
from hapticli.session.writer import SessionWriter

REGS = RawRegisters(
    quaternion=(16384, 0, 0, 0), linear_acceleration=(0, 0, 0), gravity=(0, 0, 981), gyro=(0, 0, 0), calibration=0xFF
)

# name: (sequence numbers as they arrive, lost, duplicates, reordered, resets)
RUNS = {
    "a duplicated frame": ([*range(10), 9, *range(10, 20)], 0, 1, 0, 0),
    "a device reset": ([*range(5000, 5002), 0, 1, 2, 3], 0, 0, 0, 1),
    "a reset from the top half": ([*range(40000, 40010), 0, 1, 2], 0, 0, 0, 1),
    "two frames swapped": ([0, 1, 3, 2, 4, 5], 0, 0, 1, 0),
    "frames lost across the wrap": ([65533, 65534, 2, 3], 3, 0, 0, 0),
    "a frame lost, a late one, a repeat": ([0, 1, 2, 4, 6, 5, 5, 7], 1, 1, 1, 0),
}


def _live(seq: list[int]) -> tuple[int, int, int, int]:
    decoder = FrameDecoder()
    for i, s in enumerate(seq):
        decoder.feed(encode_frame(s, 10_000 * i, REGS))
    c = decoder.sequence
    assert decoder.frames == len(seq) and decoder.lost == c.lost
    return c.lost, c.duplicates, c.reordered, c.resets


def _offline(seq: list[int], path: Path) -> tuple[int, int, int, int]:
    with SessionWriter(path, {}) as w:
        for i, s in enumerate(seq):
            w.write_imu(
                SimpleNamespace(
                    t=1.0 + 0.01 * i,
                    seq=s,
                    orientation=np.array([0.0, 0.0, 0.0, 1.0]),
                    linear_acceleration=np.zeros(3),
                    gravity=np.array([0.0, 0.0, 9.81]),
                    angular_velocity=np.zeros(3),
                    calibration=np.array([3, 3, 3, 3]),
                )
            )
    s = summarize(path)
    assert load_session(path, require=("imu",)).lost_frames == s.lost_frames
    return s.lost_frames, s.duplicate_frames, s.reordered_frames, s.device_resets


@pytest.mark.parametrize("run", RUNS.values(), ids=RUNS.keys())
def test_live_and_offline_counts_follow_one_rule(tmp_path: Path, run: tuple) -> None:
    seq, *expected = run
    assert _live(seq) == tuple(expected)
    assert _offline(seq, tmp_path / "s.mcap") == tuple(expected)
