"""The numpy rotation helpers agree with scipy's Rotation."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.kinematics.rotations import matrix_quat_xyzw, matrix_rotvec, rotvec_matrix, rpy_matrix


def test_rpy_matrix_is_urdf_fixed_axis_xyz():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-np.pi, np.pi, (20, 3)):
        np.testing.assert_allclose(rpy_matrix(rpy), Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-14)


def test_rotvec_round_trips_including_tiny_and_near_pi_angles():
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-9, 1e-7, 1e-5, 3.1, 3.14159], rng.uniform(0, np.pi - 0.01, 34)])
    v = axes * angles[:, None]
    R = rotvec_matrix(v)
    np.testing.assert_allclose(R, Rotation.from_rotvec(v).as_matrix(), atol=1e-13)
    np.testing.assert_allclose(matrix_rotvec(R), v, atol=1e-7)


def test_quaternion_matches_scipy_with_w_non_negative():
    # random rotations, and turns by pi about each axis and a diagonal (Shepperd's other three branches)
    Rs = np.concatenate(
        [
            Rotation.random(50, random_state=2).as_matrix(),
            Rotation.from_rotvec(np.pi * np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.0, 0.8]])).as_matrix(),
        ]
    )
    ref = Rotation.from_matrix(Rs).as_quat()
    ref[ref[:, 3] < 0] *= -1.0
    for R, r in zip(Rs, ref, strict=True):  # one matrix, as the sensor model asks
        q = matrix_quat_xyzw(R)
        assert q.shape == (4,) and q[3] >= 0
        # at w = 0 the sign is free: q and -q are the same rotation
        assert np.allclose(q, r, atol=1e-12) or (abs(r[3]) < 1e-12 and np.allclose(q, -r, atol=1e-12))
    batch = matrix_quat_xyzw(Rs.reshape(3, 18, 3, 3))  # and a batch, as /tf asks
    assert batch.shape == (3, 18, 4)
    np.testing.assert_allclose(batch.reshape(-1, 4)[:50], ref[:50], atol=1e-12)
