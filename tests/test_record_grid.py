"""The blind grid plan: rays from the region's faces into it, reachable, coarse to fine, refusals in one line."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from hapticli.config.arm import load_arm
from hapticli.errors import InputError
from hapticli.record.explore import Region
from hapticli.record.grid import GRID_SPACING, MIN_TRAVEL, grid_plan
from hapticli.record.path import solve_ray
from hapticli.record.reach import TABLE_MARGIN, Reach

# boxes like Region.around gives for the halfpipe in front of planar4 and a torus in front of arm6
REGIONS = {
    "planar4": Region(np.array([0.145, -0.07, 0.0]), np.array([0.355, 0.07, 0.11])),
    "arm6": Region(np.array([0.215, -0.105, 0.0]), np.array([0.425, 0.105, 0.08])),
}


@functools.cache
def plan(arm_name: str, count: int):
    return grid_plan(REGIONS[arm_name], load_arm(arm_name), count)


def inside(region: Region, p: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.all(p >= region.lo - tol) and np.all(p <= region.hi + tol))


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_rays_start_on_the_regions_faces_and_cross_it_above_the_table(arm_name: str) -> None:
    region, rays = REGIONS[arm_name], plan(arm_name, 24).rays
    assert len(rays) == 24
    for ray in rays:
        on_face = np.isclose(ray.start, region.lo) | np.isclose(ray.start, region.hi)
        assert inside(region, ray.start) and on_face.any()
        assert inside(region, ray.point(1e-3)), "a ray points into the region"
        end = ray.point(ray.max_travel)
        assert inside(region, end) and end[2] >= TABLE_MARGIN - 1e-9
        assert ray.max_travel >= MIN_TRAVEL


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_rays_come_from_above_and_from_the_sides(arm_name: str) -> None:
    d = np.array([r.direction for r in plan(arm_name, 24).rays])
    assert (d[:, 2] < -0.9).sum() >= 3, "rays from above"
    assert (np.abs(d[:, 2]) < 0.5).sum() >= 3, "rays from the sides"


def test_a_planar_arms_rays_lie_in_its_plane() -> None:
    arm = load_arm("planar4")
    for ray in plan("planar4", 24).rays:
        assert abs(ray.start @ arm.plane_normal) < 1e-9 and abs(ray.direction @ arm.plane_normal) < 1e-9


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_every_ray_is_reachable_over_its_whole_travel(arm_name: str) -> None:
    arm = load_arm(arm_name)
    for ray in plan(arm_name, 12).rays:
        assert solve_ray(arm, ray, Reach(arm).q_home).complete


@pytest.mark.parametrize("arm_name", ["planar4", "arm6"])
def test_a_smaller_grid_is_the_prefix_of_a_larger_and_spread_out(arm_name: str) -> None:
    small, large = plan(arm_name, 8), plan(arm_name, 24)
    for a, b in zip(small.rays, large.rays[:8], strict=True):
        np.testing.assert_array_equal(a.start, b.start)
        np.testing.assert_array_equal(a.direction, b.direction)
    starts = np.array([r.start for r in small.rays])
    gaps = [np.linalg.norm(a - b) for a, b in itertools.combinations(starts, 2)]
    assert min(gaps) > 5 * GRID_SPACING, "the first rays of a grid are far apart, not lattice neighbours"


def test_travel_passes_over_the_regions_top() -> None:
    assert plan("planar4", 8).travel_height() > REGIONS["planar4"].hi[2]


@pytest.mark.parametrize(
    ("arm_name", "region", "says"),
    [
        ("arm6", Region(np.array([2.0, 2.0, 0.0]), np.array([2.2, 2.2, 0.1])), "within reach of arm 'arm6'"),
        ("planar4", Region(np.array([0.2, 0.5, 0.0]), np.array([0.3, 0.6, 0.1])), "does not cross the arm's plane"),
    ],
)
def test_a_region_the_arm_cannot_explore_is_refused_in_one_line(arm_name: str, region: Region, says: str) -> None:
    with pytest.raises(InputError) as err:
        grid_plan(region, load_arm(arm_name), 10)
    assert says in str(err.value) and region.text() in str(err.value) and "\n" not in str(err.value)


def test_a_count_below_one_is_refused() -> None:
    with pytest.raises(InputError, match="at least 1"):
        grid_plan(REGIONS["planar4"], load_arm("planar4"), 0)
