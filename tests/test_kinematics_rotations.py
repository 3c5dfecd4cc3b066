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
    for R in Rotation.random(50, random_state=2).as_matrix():
        q = matrix_quat_xyzw(R)
        ref = Rotation.from_matrix(R).as_quat()
        ref = -ref if ref[3] < 0 else ref
        np.testing.assert_allclose(q, ref, atol=1e-12)
        assert q[3] >= 0
