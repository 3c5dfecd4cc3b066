"""The spring's constant-curvature bend: pad pose, lateral shift, and the detector's inverse."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hapticli.config.arm import load_arm
from hapticli.kinematics.spring import (
    arc_offset,
    bend_angle,
    bend_from_orientation,
    contact_estimate,
    face_direction,
    pad_pose,
)

L = 0.015


@pytest.fixture(scope="module")
def sensor():
    return load_arm("planar4").sensor


def test_unbent_pad_is_spring_length_along_the_finger(sensor):
    R_tip = Rotation.from_euler("xyz", [0.2, -0.4, 1.0]).as_matrix()
    p_tip = np.array([0.1, 0.2, 0.3])
    R_s, p_pad = pad_pose(sensor, R_tip, p_tip)
    np.testing.assert_allclose(p_pad, p_tip + L * R_tip[:, 2], atol=1e-15)
    np.testing.assert_allclose(R_s, R_tip, atol=1e-15)  # planar4 mounts the sensor without rotation


@pytest.mark.parametrize("theta", [1e-7, 1e-3, 0.2, 0.5, 0.7])
def test_arc_end_lies_on_the_bent_circle(theta):
    # bending about +y tips the finger towards +x: centre of curvature at (L/theta, 0, 0)
    end = arc_offset(np.array([0.0, theta, 0.0]), L)
    radius = L / theta
    np.testing.assert_allclose(np.linalg.norm(end - [radius, 0.0, 0.0]), radius, rtol=1e-9)
    np.testing.assert_allclose(end, [L * (1 - np.cos(theta)) / theta, 0.0, L * np.sin(theta) / theta], atol=1e-12)


def test_lateral_shift_grows_with_bend_and_points_the_way_the_pad_tilts():
    shifts = [arc_offset(np.array([0.0, th, 0.0]), L)[0] for th in (0.1, 0.3, 0.5, 0.7)]
    assert all(b > a > 0 for a, b in itertools.pairwise(shifts))
    # bending about +x tips the finger towards -y, and so does the pad centre
    off = arc_offset(np.array([0.4, 0.0, 0.0]), L)
    assert off[1] < -1e-3 and abs(off[0]) < 1e-15


def test_twist_about_the_finger_is_ignored(sensor):
    b = np.array([0.2, -0.3, 0.0])
    R1, p1 = pad_pose(sensor, np.eye(3), np.zeros(3), b)
    R2, p2 = pad_pose(sensor, np.eye(3), np.zeros(3), b + np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(R1, R2, atol=1e-15)
    np.testing.assert_allclose(p1, p2, atol=1e-15)


def test_bend_from_orientation_inverts_pad_pose_batched(sensor):
    rng = np.random.default_rng(5)
    R_tip = Rotation.random(20, random_state=6).as_matrix()
    p_tip = rng.normal(size=(20, 3))
    bends = np.column_stack([rng.uniform(-0.5, 0.5, (20, 2)), np.zeros(20)])
    R_s, p_pad = pad_pose(sensor, R_tip, p_tip, bends)
    np.testing.assert_allclose(bend_from_orientation(sensor, R_tip, R_s), bends, atol=1e-12)
    point, normal, angle = contact_estimate(sensor, R_tip, p_tip, R_s)
    np.testing.assert_allclose(point, p_pad, atol=1e-12)
    np.testing.assert_allclose(normal, -face_direction(sensor, R_s), atol=1e-12)
    np.testing.assert_allclose(angle, bend_angle(bends), atol=1e-12)


def test_contact_estimate_for_a_pad_flat_on_a_tilted_floor(sensor):
    # finger pointing straight down; the floor tilted 30 degrees: the pad's face points into it
    R_tip = Rotation.from_euler("y", np.pi).as_matrix()
    n = np.array([np.sin(np.radians(30)), 0.0, np.cos(np.radians(30))])
    R_s = Rotation.align_vectors([-n], [R_tip[:, 2]])[0].as_matrix() @ R_tip
    point, normal, angle = contact_estimate(sensor, R_tip, np.zeros(3), R_s)
    np.testing.assert_allclose(normal, n, atol=1e-12)
    np.testing.assert_allclose(angle, np.radians(30), atol=1e-12)
    # the pad centre slid downhill (towards -x here, where the face turned) by L(1-cos)/theta
    th = np.radians(30)
    assert point[0] == pytest.approx(-L * (1 - np.cos(th)) / th, abs=1e-12)


def test_pad_pose_matches_scipy_and_broadcasts(sensor):
    """The compiled pad pose against scipy's rotations, with a turned mount, over mixed leading shapes."""
    from dataclasses import replace

    mounted = replace(sensor, mount_rpy=np.array([0.3, -0.2, 1.1]))
    rng = np.random.default_rng(8)
    R_tip = Rotation.random((4 * 5), random_state=9).as_matrix().reshape(4, 5, 3, 3)
    p_tip = rng.normal(size=3)  # one tip position for all
    bends = np.column_stack([rng.uniform(-0.6, 0.6, (5, 2)), rng.normal(size=5)])  # twist to be dropped
    R_s, p_pad = pad_pose(mounted, R_tip, p_tip, bends)
    assert R_s.shape == (4, 5, 3, 3) and p_pad.shape == (4, 5, 3)
    mount = Rotation.from_euler("xyz", mounted.mount_rpy).as_matrix()
    untwisted = bends * [1.0, 1.0, 0.0]
    expected_R = R_tip @ Rotation.from_rotvec(untwisted).as_matrix() @ mount
    expected_p = p_tip + np.einsum("...ij,...j->...i", R_tip, arc_offset(untwisted, L))
    np.testing.assert_allclose(R_s, expected_R, atol=1e-14)
    np.testing.assert_allclose(p_pad, expected_p, atol=1e-15)
