"""Plans: the TOML format, its errors, and rays spread over the reachable side of an object (no bench)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from support.shared import shared_mesh

from hapticli.cli.main import cli
from hapticli.config.arm import load_arm
from hapticli.errors import ConfigError, InputError
from hapticli.kinematics.chain import forward
from hapticli.kinematics.spring import pad_pose
from hapticli.record.path import MAX_JOINT_STEP, solve_ray
from hapticli.record.plan import DEFAULT_APPROACH_SPEED, SAFE_MARGIN, load_plan, parse_plan
from hapticli.record.reach import APPROACH_TILT, STANDOFF
from hapticli.record.spread import DEFAULT_CONTACTS, spread_rays
from hapticli.record.travel import plan_travel
from hapticli.sim.config import load_sim_config
from hapticli.sim.objects import load_stl, place_on_table
from hapticli.sim.world import object_in_base

PLAN = """
approach_speed = 0.01
safe_height = 0.2
[[rays]]
start = [0.30, 0.0, 0.15]
direction = [0.0, 0.0, -2.0]
max_travel = 0.06
[[rays]]
start = [0.20, 0.0, 0.05]
direction = [1.0, 0.0, 0.0]
max_travel = 0.04
speed = 0.03
"""


def test_plan_file_is_read_with_defaults_and_unit_directions(tmp_path: Path) -> None:
    path = tmp_path / "plan.toml"
    path.write_text(PLAN)
    plan = load_plan(path)
    assert len(plan.rays) == 2
    assert plan.approach_speed == 0.01 and plan.safe_height == 0.2 and plan.travel_height() == 0.2
    np.testing.assert_allclose(plan.rays[0].direction, [0.0, 0.0, -1.0])
    assert plan.rays[0].speed == 0.01  # the plan's default
    assert plan.rays[1].speed == 0.03  # its own
    np.testing.assert_allclose(plan.rays[1].point(0.01), [0.21, 0.0, 0.05])


def test_plan_written_as_toml_reads_back_the_same(tmp_path: Path) -> None:
    path = tmp_path / "plan.toml"
    path.write_text(PLAN)
    plan = load_plan(path)
    again = tmp_path / "again.toml"
    again.write_text(plan.to_toml())
    back = load_plan(again)
    assert back.safe_height == plan.safe_height and back.approach_speed == plan.approach_speed
    for a, b in zip(plan.rays, back.rays, strict=True):
        np.testing.assert_allclose(a.start, b.start, atol=1e-6)
        np.testing.assert_allclose(a.direction, b.direction, atol=1e-6)
        assert a.max_travel == pytest.approx(b.max_travel) and a.speed == b.speed


def test_plan_syntax_error_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "plan.toml"
    path.write_text("approach_speed = 0.02\n[[rays]]\nstart = [0.3, 0.0,, 0.1]\nmax_travel = 0.05\n")
    with pytest.raises(ConfigError, match="line 3"):
        load_plan(path)


START = "start = [0.3, 0.0, 0.1]"
DOWN = "direction = [0.0, 0.0, -1.0]"


@pytest.mark.parametrize(
    ("ray", "message"),
    [
        (f"{START}\ndirection = [0.0, 0.0, 0.0]\nmax_travel = 0.05", r"rays\[0\].*non-zero"),
        (f"{START}\n{DOWN}\nmax_travel = -0.05", r"rays\[0\].max_travel"),
        (f"{START}\n{DOWN}\nmax_travel = 0.05\nspeed = 2.0", r"rays\[0\].speed"),
        (f"{DOWN}\nmax_travel = 0.05", r"rays\[0\]: missing key 'start'"),
        (f"start = [0.3, 0.0]\n{DOWN}\nmax_travel = 0.05", r"rays\[0\].start: expected 3"),
    ],
)
def test_bad_ray_values_name_the_ray(ray: str, message: str) -> None:
    import tomllib

    with pytest.raises(ConfigError, match=message):
        parse_plan(tomllib.loads(f"[[rays]]\n{ray}\n"), "plan.toml")


def test_a_plan_without_rays_is_refused() -> None:
    with pytest.raises(ConfigError, match="missing key 'rays'"):
        parse_plan({"approach_speed": 0.02}, "plan.toml")


def _first_hits(mesh: trimesh.Trimesh, plan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    starts = np.array([r.start for r in plan.rays])
    dirs = np.array([r.direction for r in plan.rays])
    tri, ray, loc = mesh.ray.intersects_id(starts, dirs, multiple_hits=False, return_locations=True)
    order = np.argsort(ray)
    assert np.array_equal(ray[order], np.arange(len(starts))), "every ray must meet the object"
    return loc[order], mesh.face_normals[tri[order]], dirs


def test_planar_rays_lie_in_the_arm_plane_meet_faces_obliquely_and_are_reachable() -> None:
    arm = load_arm("planar4")
    box = trimesh.creation.box([0.10, 0.08, 0.08])
    box.apply_translation([0.28, 0.0, 0.04])
    plan = spread_rays(box, arm, 8)
    assert len(plan.rays) == 8
    assert plan.safe_height > box.bounds[1, 2]
    hits, normals, dirs = _first_hits(box, plan)
    starts = np.array([r.start for r in plan.rays])
    np.testing.assert_allclose(starts[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(dirs[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(hits - starts, axis=1), STANDOFF, atol=0.002)
    tilt = np.arccos(np.clip(-np.einsum("ij,ij->i", normals, dirs), -1, 1))
    np.testing.assert_allclose(tilt, APPROACH_TILT, atol=np.radians(0.5))
    assert normals[:, 2].min() > -0.2  # nothing from below
    for ray in plan.rays:
        assert solve_ray(arm, ray, None).complete
    # spread: no two rays aim at nearly the same spot
    d = np.linalg.norm(hits[:, None] - hits[None], axis=-1) + np.eye(len(hits))
    assert d.min() > 0.005


def _default_plan(name: str):
    arm = load_arm("planar4")
    mesh = object_in_base(load_sim_config(None, overrides={"object": {"name": name}}))
    return arm, mesh, spread_rays(mesh, arm, DEFAULT_CONTACTS[name])


@pytest.mark.parametrize("name", ["stairs", "halfpipe"])
def test_a_smaller_spread_plan_is_nested_in_a_larger_one(name: str) -> None:
    """The paper study scores its 30-contact rows on the 100-ray sessions' first 30 rays: that needs the
    rays of an n-ray plan to be exactly rays of any larger plan (same seed), only in another travel order."""
    arm, mesh, small = _default_plan(name)
    large = spread_rays(mesh, arm, 40)
    assert len(large.rays) == 40
    rays = {(tuple(r.start), tuple(r.direction)) for r in large.rays}
    assert all((tuple(r.start), tuple(r.direction)) in rays for r in small.rays)


def test_default_stairs_plan_touches_steps_top_and_angled_face() -> None:
    _, stairs, plan = _default_plan("stairs")
    assert len(plan.rays) == 15
    hits, normals, _ = _first_hits(stairs, plan)
    up = normals[:, 2] > 0.99
    heights = {round(float(z), 3) for z in hits[up, 2]}
    assert {0.03, 0.05, 0.1} <= heights  # first and second tread, top
    assert np.sum(normals[:, 0] < -0.99) >= 3  # risers facing the arm
    angled = np.abs(normals @ np.array([1.0, 0.0, 1.0]) / np.sqrt(2) - 1.0) < 1e-3
    assert np.sum(angled) >= 2  # the 45-degree face beyond the top


def test_default_halfpipe_plan_touches_dent_tops_and_side() -> None:
    _, halfpipe, plan = _default_plan("halfpipe")
    assert len(plan.rays) == 13
    hits, normals, _ = _first_hits(halfpipe, plan)
    centre = halfpipe.bounds.mean(axis=0)[0]
    dent = hits[:, 2] < 0.079
    dent &= normals[:, 0] > -0.99  # not the side
    assert np.sum(dent) >= 5 and np.ptp(normals[dent, 0]) > 1.0  # both slopes of the dent
    tops = (normals[:, 2] > 0.99) & (np.abs(hits[:, 2] - 0.08) < 1e-3)
    assert np.any(hits[tops, 0] < centre) and np.any(hits[tops, 0] > centre)  # both flat tops
    assert np.sum(normals[:, 0] < -0.99) >= 2  # the side facing the arm


@pytest.mark.parametrize("name", ["stairs", "halfpipe"])
def test_travel_between_default_rays_keeps_the_pad_off_the_object(name: str) -> None:
    """Every travel leg of the default plan, from the parking pose on: solved, continuous in joint space,
    the pad on its straight line, and clear of the object and the table except where it reaches the ray's
    start (which is STANDOFF from the surface it aims at)."""
    arm, mesh, plan = _default_plan(name)
    q = np.zeros(arm.dof)
    for ray in plan.rays:
        R, p = forward(arm, q)
        legs = plan_travel(arm, q, pad_pose(arm.sensor, R, p)[1], R[:, 2], ray, plan.travel_height())
        for leg in legs:
            assert np.max(np.abs(np.diff(leg.q, axis=0))) <= MAX_JOINT_STEP
            R_l, p_l = forward(arm, leg.q)
            pads = p_l + arm.sensor.spring_length * R_l[:, :, 2]
            a, b = pads[0], pads[-1]
            u = np.clip((pads - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0.0, 1.0)
            assert np.max(np.linalg.norm(pads - (a + u[:, None] * (b - a)), axis=1)) < 5e-4  # straight
            far = np.linalg.norm(pads - ray.start, axis=1) > 0.005
            _, distance, _ = trimesh.proximity.closest_point(mesh, pads[far])
            clear = np.minimum(distance, pads[far, 2])
            assert clear.min() > 0.012, f"pad within {clear.min() * 1000:.1f} mm of the object in travel"
        path = solve_ray(arm, ray, legs[-1].q[-1])
        assert np.max(np.abs(path.q[0] - legs[-1].q[-1])) <= MAX_JOINT_STEP
        q = path.q[0]


def test_plan_without_safe_height_travels_above_its_starts_or_the_object() -> None:
    plan = parse_plan(
        {
            "rays": [
                {"start": [0.3, 0.0, 0.12], "direction": [0.0, 0.0, -1.0], "max_travel": 0.05},
                {"start": [0.2, 0.0, 0.05], "direction": [1.0, 0.0, 0.0], "max_travel": 0.05},
            ]
        },
        "plan.toml",
    )
    assert plan.safe_height is None
    assert plan.travel_height() == pytest.approx(0.12 + SAFE_MARGIN)
    over = plan.with_object(0.15, STANDOFF)
    assert over.travel_height() == pytest.approx(0.15 + STANDOFF + SAFE_MARGIN)
    assert over.with_object(0.30, STANDOFF).safe_height == over.safe_height  # a given height is kept
    with pytest.raises(ConfigError, match="safe_height"):
        parse_plan(
            {
                "safe_height": -1.0,
                "rays": [{"start": [0.3, 0.0, 0.1], "direction": [0.0, 0.0, -1.0], "max_travel": 0.05}],
            },
            "plan.toml",
        )


def test_nothing_within_reach_is_an_input_error() -> None:
    far = trimesh.creation.box([0.1, 0.1, 0.1])
    far.apply_translation([3.0, 0.0, 0.05])
    with pytest.raises(InputError, match="within reach"):
        spread_rays(far, load_arm("planar4"), 5)


def test_arm6_rays_over_a_shared_mesh_start_outside_and_are_reachable() -> None:
    path = shared_mesh("YcbMustardBottle.stl")
    arm = load_arm("arm6")
    bottle = place_on_table(load_stl(path, 0.15), np.array([0.30, 0.0]))
    plan = spread_rays(bottle, arm, 6)
    assert len(plan.rays) == 6
    hits, normals, _ = _first_hits(bottle, plan)
    starts = np.array([r.start for r in plan.rays])
    assert not bottle.contains(starts).any()
    np.testing.assert_allclose(np.linalg.norm(hits - starts, axis=1), STANDOFF, atol=0.002)
    assert np.ptp(normals, axis=0).max() > 0.5  # from more than one side
    for ray in plan.rays:
        assert solve_ray(arm, ray, None).length > STANDOFF


def test_cli_refuses_conflicting_or_missing_plan_options(tmp_path: Path) -> None:
    runner = CliRunner()
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    out = tmp_path / "s.mcap"
    both = runner.invoke(cli, ["record", "--sim", "stairs", "--plan", str(plan), "--contacts", "3", "-o", str(out)])
    assert both.exit_code == 2 and "either --plan or --contacts" in both.output
    real = runner.invoke(cli, ["record", "--arm", "planar4", "-o", str(out)])
    assert real.exit_code == 2 and "needs --plan" in real.output
    plan.write_text("[[rays]]\nstart = [0.3, 0.0,, 0.1]\n")
    broken = runner.invoke(cli, ["record", "--sim", "stairs", "--plan", str(plan), "-o", str(out)])
    assert broken.exit_code == 2 and "line 2" in broken.output
    assert not out.exists()
    scaled = runner.invoke(cli, ["record", "--sim", "stairs", "--lockstep", "--time-scale", "3", "-o", str(out)])
    assert scaled.exit_code == 2 and "--time-scale is for the real-time bench" in scaled.output
    assert not out.exists()
    assert DEFAULT_APPROACH_SPEED > 0
