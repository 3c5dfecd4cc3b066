"""IMU times rebuilt on the sensor's frame clock: stamp steps removed, the shift onto the joint clock
found from the gyro against forward kinematics."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.config.arm import load_arm
from hapticli.detection.timebase import predicted_body_rate, rebuild_imu_times
from hapticli.hardware.bno055_frame import unwrap_sequence
from hapticli.hardware.sample_clock import FRAME_PERIOD, regular_grid


def stepped(t: np.ndarray, rng: np.random.Generator, size: float = 0.08) -> np.ndarray:
    """Stamps through a mapping whose offset steps once a second (a host clock fit's refits)."""
    blocks = np.floor((t - t[0]) / 1.0).astype(int)
    return t + rng.uniform(-size, size, blocks.max() + 1)[blocks]


def test_sequence_numbers_unwrap_across_the_u16_boundary_and_reordering():
    seq = np.array([65533, 65534, 65535, 1, 0, 2, 5]) % 65536  # a reordered pair and two lost frames
    assert unwrap_sequence(seq).tolist() == [0, 1, 2, 4, 3, 5, 8]


def test_the_grid_removes_stamp_steps_and_keeps_lost_frames_slots():
    rng = np.random.default_rng(1)
    index = np.delete(np.arange(1000), [100, 101, 500])  # three lost frames
    truth = 10.0 + FRAME_PERIOD * index
    stamps = stepped(truth, rng)
    stamps[0] = truth[0]
    grid, steps = regular_grid(stamps, index % 65536)
    assert np.allclose(grid, truth)
    assert steps >= 5


def test_the_shift_onto_the_joint_clock_is_found_from_the_gyro():
    arm = load_arm("planar4")
    rng = np.random.default_rng(2)
    tj = np.arange(0.0, 20.0, 0.01)
    freq = np.array([0.3, 0.5, 0.7, 1.1])
    q = 0.6 * np.sin(2 * np.pi * freq * tj[:, None]) * np.array([0.5, 1.0, 1.0, 1.0])
    qdot = 0.6 * 2 * np.pi * freq * np.cos(2 * np.pi * freq * tj[:, None]) * np.array([0.5, 1.0, 1.0, 1.0])
    true_t = np.arange(0.003, 19.9, FRAME_PERIOD)  # IMU frames at a phase of their own
    rate = predicted_body_rate(arm, q, qdot)
    gyro = np.column_stack([np.interp(true_t - FRAME_PERIOD / 2, tj, rate[:, k]) for k in range(3)])  # frame mean
    gyro += rng.normal(0.0, 0.02, gyro.shape)
    stamps = stepped(true_t, rng) + 0.04  # and a constant offset of the mapping from the start
    t, tb = rebuild_imu_times(stamps, gyro, tj, q, qdot, arm, np.arange(len(stamps)))
    assert np.abs(t - true_t).max() < 0.002
    assert tb.steps > 10 and tb.deviation_max > 0.05
    assert tb.shift == pytest.approx(true_t[0] - stamps[0], abs=0.002)
