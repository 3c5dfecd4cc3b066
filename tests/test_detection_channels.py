"""The detector's compiled per-sample channel maths against independent numpy computations of the same
quantities (np.interp per column, einsum, a cumulative gap count), on random inputs with the edge cases
the stream meets: times on, before and after the joint samples, one joint sample, gaps."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hapticli.detection.channels import (
    MAX_JOINT_GAP,
    MODEL_ERROR,
    arm_acceleration,
    arm_motion_known,
    contact_acceleration,
    interpolate_joints,
    sensor_in_base,
)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def joint_times(rng, n):
    return np.cumsum(rng.uniform(0.005, 0.015, n))


def test_interpolation_is_np_interp_per_column(rng):
    for n in (1, 2, 5, 40):
        tj = joint_times(rng, n)
        q = rng.normal(size=(n, 4))
        t = np.concatenate([rng.uniform(tj[0] - 0.05, tj[-1] + 0.05, 200), tj, [tj[0] - 1.0, tj[-1] + 1.0]])
        expected = np.stack([np.interp(t, tj, q[:, c]) for c in range(4)], axis=1)
        np.testing.assert_allclose(interpolate_joints(tj, q, t), expected, rtol=1e-13, atol=1e-15)


def test_sensor_in_base_composes_like_scipy(rng):
    alignment = Rotation.random(random_state=1)
    q = Rotation.random(50, random_state=2).as_quat() * rng.uniform(0.97, 1.03, (50, 1))  # not quite unit
    np.testing.assert_allclose(
        sensor_in_base(alignment, q), (alignment * Rotation.from_quat(q)).as_matrix(), atol=1e-14
    )


def test_contact_acceleration_is_the_best_delay_residual(rng):
    n, k = 30, 9
    lin = rng.normal(size=(n, 3))
    R = Rotation.random(n, random_state=3).as_matrix()
    a_arm = rng.normal(size=(n, k, 3))
    body = np.einsum("nji,nkj->nki", R, a_arm)  # R^T a
    residual = np.linalg.norm(lin[:, None, :] - body, axis=-1).min(axis=1)
    expected = np.maximum(residual - MODEL_ERROR * np.linalg.norm(body, axis=-1).max(axis=1), 0.0)
    assert (expected > 0).any() and (expected == 0).any()  # both sides of the clamp are exercised
    np.testing.assert_allclose(contact_acceleration(lin, R, a_arm), expected, rtol=1e-12, atol=1e-14)


def test_arm_acceleration_differences_the_interpolated_velocity(rng):
    tj = joint_times(rng, 60)
    v = rng.normal(size=(60, 3))
    t = rng.uniform(tj[5], tj[-5], 20)
    step, max_delay = 0.01, 0.02
    a = arm_acceleration(tj, v, t, step, max_delay)
    delays = np.linspace(0.0, max_delay, a.shape[1])
    for i, d in enumerate(delays):
        lo, hi = interpolate_joints(tj, v, t - d - step), interpolate_joints(tj, v, t - d + step)
        np.testing.assert_allclose(a[:, i], (hi - lo) / (2 * step), rtol=1e-12, atol=1e-12)


def test_motion_known_is_no_gap_in_the_differenced_span(rng):
    step, max_delay = 0.01, 0.02
    tj = joint_times(rng, 200)
    tj[80:] += 0.05  # a gap of several periods (late or lost TPDOs)
    tj[150:] += 0.03
    t = rng.uniform(tj[0] - 0.05, tj[-1] + 0.05, 500)
    bad = np.concatenate([[0], np.cumsum(np.diff(tj) > MAX_JOINT_GAP * step)])
    lo = np.clip(np.searchsorted(tj, t - max_delay - step) - 1, 0, len(tj) - 1)
    hi = np.minimum(np.searchsorted(tj, t + step), len(tj) - 1)
    expected = bad[hi] - bad[lo] == 0
    assert expected.any() and not expected.all()
    np.testing.assert_array_equal(arm_motion_known(tj, t, step, max_delay), expected)
