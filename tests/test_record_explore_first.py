"""The exploration's first touches, chosen from the region alone: where they cross it and how they meet it."""

from __future__ import annotations

import numpy as np

from hapticli.config.arm import load_arm
from hapticli.record.explore import Region
from hapticli.record.explore.first import SIDE_LIFT, first_aims
from hapticli.record.explore.space import Space
from hapticli.record.reach import APPROACH_TILT, TABLE_MARGIN

REGION = Region(np.array([0.25, -0.09, 0.0]), np.array([0.39, 0.09, 0.18]))
CENTRE = np.array([0.32, 0.0])


def _closest_to_centre_line(ray) -> np.ndarray:
    """The point (3,) of the ray's line nearest the region's vertical centre line."""
    h = ray.direction[:2]
    t = float((CENTRE - ray.start[:2]) @ h / (h @ h))
    return ray.start + t * ray.direction


def test_a_6dof_side_ray_runs_level_tilted_sideways_then_one_tilted_down() -> None:
    sides = first_aims(Space.of(REGION, load_arm("arm6")), 0.02)[1:]
    assert len(sides) == 4
    inwards = [np.array(v) for v in ([1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0])]  # the -x, +x, -y, +y faces
    for group, inward in zip(sides, inwards, strict=True):
        level, down = group[:2], group[2]
        for aim in level:
            d = aim.ray.direction
            assert abs(d[2]) < 1e-12  # horizontal: an upright wall meets the pad tilted only sideways
            np.testing.assert_allclose(_closest_to_centre_line(aim.ray), [*CENTRE, TABLE_MARGIN + SIDE_LIFT], atol=1e-9)
            assert np.isclose(np.arccos(d[:2] @ inward), APPROACH_TILT)
        assert level[0].ray.direction @ level[1].ray.direction < np.cos(APPROACH_TILT)  # one each way
        assert np.isclose(np.arcsin(-down.ray.direction[2]), APPROACH_TILT)


def test_a_planar_arm_tilts_its_side_rays_down_in_its_plane() -> None:
    arm = load_arm("planar4")
    sides = first_aims(Space.of(REGION, arm), 0.02)[1:]
    assert [len(group) for group in sides] == [1, 1]
    for (aim,) in sides:
        d = aim.ray.direction
        assert abs(d @ np.asarray(arm.plane_normal, dtype=float)) < 1e-12
        assert np.isclose(np.arcsin(-d[2]), APPROACH_TILT)
