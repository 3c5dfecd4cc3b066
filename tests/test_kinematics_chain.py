"""Forward/inverse kinematics against hand-computed poses, finite differences and round trips."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.config.arm import load_arm
from hapticli.kinematics.chain import Unreachable, forward, inverse, jacobian, link_poses


@pytest.fixture(scope="module")
def planar4():
    return load_arm("planar4")


@pytest.fixture(scope="module")
def arm6():
    return load_arm("arm6")


def _planar_hand(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """planar4 by hand: links 0.16, 0.14, 0.10, 0.05 from the shoulder at z = 0.30, all about +y (a
    positive angle turns the arm down); returns the tip position (x, z) and the finger direction."""
    lengths = [0.16, 0.14, 0.10, 0.05]
    phi = np.cumsum(q)
    x = sum(L * np.cos(a) for L, a in zip(lengths, phi, strict=True))
    z = 0.30 - sum(L * np.sin(a) for L, a in zip(lengths, phi, strict=True))
    return np.array([x, 0.0, z]), np.array([np.cos(phi[-1]), 0.0, -np.sin(phi[-1])])


@pytest.mark.parametrize(
    "q",
    [
        [0.0, 0.0, 0.0, 0.0],
        [np.pi / 2, 0.0, 0.0, 0.0],
        [0.3, -0.4, 0.5, 1.0],
        [1.2, -1.0, -0.4, 1.8],
    ],
)
def test_planar4_forward_matches_hand_computation(planar4, q):
    q = np.array(q)
    R, p = forward(planar4, q)
    p_hand, z_hand = _planar_hand(q)
    np.testing.assert_allclose(p, p_hand, atol=1e-12)
    np.testing.assert_allclose(R[:, 2], z_hand, atol=1e-12)
    np.testing.assert_allclose(R[:, 1], [0.0, 1.0, 0.0], atol=1e-12)  # rotations about y keep y
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)


def test_zero_pose_points_forward(planar4):
    R, p = forward(planar4, np.zeros(4))
    np.testing.assert_allclose(p, [0.45, 0.0, 0.30], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_vectorised_forward_equals_one_by_one(arm_name):
    arm = load_arm(arm_name)
    rng = np.random.default_rng(1)
    Q = rng.uniform(arm.lower, arm.upper, size=(50, arm.dof))
    R, p = forward(arm, Q)
    assert R.shape == (50, 3, 3) and p.shape == (50, 3)
    for i in (0, 17, 49):
        Ri, pi = forward(arm, Q[i])
        np.testing.assert_allclose(R[i], Ri, atol=1e-14)
        np.testing.assert_allclose(p[i], pi, atol=1e-14)


def test_link_poses_end_at_the_tip(arm6):
    q = np.array([0.3, 0.5, -0.7, 0.4, 0.2, -0.3])
    R_links, p_links = link_poses(arm6, q)
    assert R_links.shape == (arm6.dof + 1, 3, 3) and p_links.shape == (arm6.dof + 1, 3)
    R, p = forward(arm6, q)
    np.testing.assert_allclose(R_links[-1], R, atol=1e-14)
    np.testing.assert_allclose(p_links[-1], p, atol=1e-14)
    # the base joint's frame sits 0.20 m above the table, turned by q0 about z
    np.testing.assert_allclose(p_links[0], [0.0, 0.0, 0.20], atol=1e-14)
    np.testing.assert_allclose(R_links[0][:, 0], [np.cos(0.3), np.sin(0.3), 0.0], atol=1e-14)


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_jacobian_matches_finite_differences(arm_name):
    arm = load_arm(arm_name)
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(3):
        q = rng.uniform(arm.lower, arm.upper)
        J = jacobian(arm, q)
        R0, p0 = forward(arm, q)
        for i in range(arm.dof):
            dq = np.zeros(arm.dof)
            dq[i] = h
            R1, p1 = forward(arm, q + dq)
            np.testing.assert_allclose((p1 - p0) / h, J[:3, i], atol=1e-5)
            # angular velocity from the rotation change: (R1 R0^T - I) / h ~ skew(w)
            W = (R1 @ R0.T - np.eye(3)) / h
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], atol=1e-5)


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_inverse_round_trip_random_reachable_targets(arm_name):
    arm = load_arm(arm_name)
    rng = np.random.default_rng(3)
    for _ in range(6):
        q_true = rng.uniform(arm.lower + 0.1, arm.upper - 0.1)
        R, p = forward(arm, q_true)
        q = inverse(arm, p, R[:, 2], seed=4)
        assert np.all(q >= arm.lower) and np.all(q <= arm.upper)
        R2, p2 = forward(arm, q)
        assert np.linalg.norm(p2 - p) < 1e-4
        assert np.arccos(np.clip(R2[:, 2] @ R[:, 2], -1, 1)) < 1e-3


def test_inverse_from_a_nearby_start_stays_near(planar4):
    q0 = np.array([1.1, -1.0, -0.4, 1.8])
    R, p = forward(planar4, q0)
    q = inverse(planar4, p + np.array([0.002, 0.0, -0.002]), R[:, 2], q0)
    assert np.max(np.abs(q - q0)) < 0.1


def test_unreachable_far_target_raises(planar4, arm6):
    with pytest.raises(Unreachable, match="out of reach"):
        inverse(planar4, np.array([1.0, 0.0, 0.1]), np.array([0.0, 0.0, -1.0]), restarts=2)
    with pytest.raises(Unreachable, match="out of reach"):
        inverse(arm6, np.array([0.0, 0.0, 1.2]), np.array([0.0, 0.0, 1.0]), restarts=2)


def test_planar_arm_rejects_targets_off_its_plane(planar4):
    with pytest.raises(Unreachable, match="plane"):
        inverse(planar4, np.array([0.25, 0.05, 0.1]), np.array([0.0, 0.0, -1.0]))
    with pytest.raises(Unreachable, match="plane"):
        inverse(planar4, np.array([0.25, 0.0, 0.1]), np.array([0.0, 1.0, -1.0]))


def test_wrong_joint_count_is_an_error(planar4):
    with pytest.raises(ValueError, match="4 joints"):
        forward(planar4, np.zeros(3))


def test_home_pose_is_read_checked_and_away_from_the_stretched_singularity(arm6):
    from hapticli.config.arm import arm_from_text
    from hapticli.errors import ConfigError
    from hapticli.kinematics.chain import jacobian

    assert np.array_equal(load_arm("planar4").home, np.zeros(4))  # no key: all zero
    # arm6's home: finger down, well inside its reach (full rank, unlike the stretched zero pose)
    R, _ = forward(arm6, arm6.home)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-3)
    assert np.linalg.matrix_rank(jacobian(arm6, arm6.home), tol=1e-3) == 6
    assert np.linalg.matrix_rank(jacobian(arm6, np.zeros(6)), tol=1e-3) < 6
    bad = arm6.source.replace("home = [0.0, -1.0,", "home = [0.0, -2.0,")
    with pytest.raises(ConfigError, match=r"home angle -2\.0 of joint shoulder"):
        arm_from_text(bad)
