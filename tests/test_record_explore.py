"""The exploration planner: sessions on the lock-step bench, its acquisition, its model and its guarantee.

The planner is handed the region, the arm and the outcomes so far and nothing else: the package imports
no simulator and no mesh library, and a session is the same whatever the object does outside the rays'
paths. Sessions here are short (a few touches, seconds on the lock-step bench) and deterministic by seed.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from support.shared import shared_mesh

from hapticli.config.arm import load_arm
from hapticli.record.benches import record_simulated
from hapticli.record.explore import ExplorePlanner, Region
from hapticli.record.explore.acquisition import RELAXED, RIM_RADIUS, STRICT, History, open_std, scored
from hapticli.record.explore.planner import RIM_BEYOND, rim_normal
from hapticli.record.explore.posterior import FREE_GAP, Posterior
from hapticli.record.explore.probes import probe_aims, probe_rays
from hapticli.record.explore.space import Space
from hapticli.record.explore.surface import predicted_surface
from hapticli.record.plan import ApproachRay
from hapticli.record.rays import Outcome, RayOutcome
from hapticli.session.reader import load_session
from hapticli.sim.config import load_sim_config
from hapticli.sim.world import object_in_base

PACKAGE = Path(__file__).resolve().parents[1] / "hapticli" / "record" / "explore"
PLANAR = load_arm("planar4")


def _session(tmp_path: Path, obj: str, arm: str, touches: int, *, name: str = "s.mcap", mesh=None, region=None):
    """Record an exploration on the lock-step bench; (the session read back, the planner)."""
    arm_cfg = load_arm(arm)
    sim = load_sim_config(None, seed=0, overrides={"object": {"name": obj}}, arm_defaults=arm_cfg.sim_defaults)
    truth = object_in_base(sim) if mesh is None else mesh
    planner = ExplorePlanner(region or Region.around(object_in_base(sim).bounds), arm_cfg, touches, seed=0)
    record_simulated(tmp_path / name, arm_cfg, sim, truth, planner)
    return load_session(tmp_path / name), planner


def _rays(session) -> list[tuple]:
    """Every ray the session ran: (start, direction, max travel), rounded far below any planning scale."""
    return [
        (
            tuple(np.round(e.fields["start"], 9)),
            tuple(np.round(e.fields["direction"], 9)),
            round(e.fields["max_travel"], 9),
        )
        for e in session.events
        if e.kind == "approach"
    ]


def _kinds(session, kind: str) -> list:
    return [e for e in session.events if e.kind == kind]


def test_the_package_imports_no_simulator_and_no_mesh() -> None:
    for path in PACKAGE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.startswith(("hapticli.sim", "trimesh")) for n in names), f"{path.name} imports {names}"
    code = (
        "import sys, hapticli.record.explore; "
        "print(sorted(m for m in sys.modules if m.startswith(('hapticli.sim', 'trimesh'))))"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "[]"


@pytest.fixture(scope="module")
def halfpipe_five(tmp_path_factory: pytest.TempPathFactory):
    """Five touches on the halfpipe with the planar arm (shared by the tests that only read it)."""
    return _session(tmp_path_factory.mktemp("five"), "halfpipe", "planar4", 5)[0]


def test_a_planar_session_explores_with_every_choice_recorded(halfpipe_five) -> None:
    session = halfpipe_five
    contacts, choices = _kinds(session, "contact"), _kinds(session, "choice")
    outcomes = [e for e in session.events if "outcome" in e.fields]  # contact, miss or unreachable: one a ray
    assert len(contacts) == 5 and len(choices) == len(outcomes)
    assert [c.fields["ray"] for c in choices] == list(range(len(choices)))
    chosen = [c for c in choices if c.fields["phase"] != "first"]
    assert chosen and all(c.fields["score"] > 0 and c.fields["surface_std"] > 0 for c in chosen)
    assert _kinds(session, "explored")[0].fields["reason"] == "5 touches made"
    # the contacts lie on the object (in its plane), not anywhere along the rays: most within the detector's
    # few mm, and every one within the pad's diameter (one on its rim is estimated from the pad's pose)
    mesh = object_in_base(
        load_sim_config(None, seed=0, overrides={"object": {"name": "halfpipe"}}, arm_defaults=PLANAR.sim_defaults)
    )
    points = np.array([c.fields["point"] for c in contacts])
    off = np.abs(trimesh.proximity.signed_distance(mesh, points))
    assert np.median(off) < 0.004 and off.max() < 2 * PLANAR.sensor.pad_radius


def test_info_lists_why_the_arm_went_where_it_went(halfpipe_five) -> None:
    from click.testing import CliRunner

    from hapticli.cli.main import cli

    session = halfpipe_five
    shown = CliRunner().invoke(cli, ["info", str(session.path), "--events", "choice,explored"])
    assert shown.exit_code == 0, shown.output
    lines = [
        line.split(None, 2) for line in shown.output.splitlines() if line.split()[1:2] in (["choice"], ["explored"])
    ]
    expected = [e for e in session.events if e.kind in ("choice", "explored")]
    assert [(float(t), kind, text) for t, kind, text in lines] == [(round(e.t, 3), e.kind, e.text) for e in expected]
    listed = CliRunner().invoke(cli, ["info", str(session.path), "--events", "choice", "--json"])
    assert [e["fields"]["ray"] for e in json.loads(listed.output)["events"]] == list(range(len(expected) - 1))
    refused = CliRunner().invoke(cli, ["info", str(session.path), "--events", "chioce"])
    assert refused.exit_code == 2 and "chioce" in refused.output and "'choice'" in refused.output


def test_the_same_seed_gives_the_same_session_and_a_shorter_one_is_its_prefix(tmp_path: Path, halfpipe_five) -> None:
    five = halfpipe_five
    again, _ = _session(tmp_path, "halfpipe", "planar4", 5, name="b.mcap")
    three, _ = _session(tmp_path, "halfpipe", "planar4", 3, name="c.mcap")
    assert _rays(five) == _rays(again)
    assert [c.fields["point"] for c in _kinds(five, "contact")] == [c.fields["point"] for c in _kinds(again, "contact")]
    assert len(_kinds(three, "contact")) == 3 and _rays(three) == _rays(five)[: len(_rays(three))]


def test_a_session_is_the_same_whatever_the_object_does_outside_the_rays_paths(tmp_path: Path, halfpipe_five) -> None:
    sim = load_sim_config(None, seed=0, overrides={"object": {"name": "halfpipe"}}, arm_defaults=PLANAR.sim_defaults)
    halfpipe = object_in_base(sim)
    region = Region.around(halfpipe.bounds)
    # more parts where no ray or travel of the session goes: beside the arm's plane, and in it out of reach
    far = [
        trimesh.creation.box((0.05, 0.05, 0.05), trimesh.transformations.translation_matrix(centre))
        for centre in ([0.30, 0.25, 0.025], [0.70, 0.0, 0.025])
    ]
    plain = halfpipe_five
    other, _ = _session(
        tmp_path,
        "halfpipe",
        "planar4",
        5,
        name="other.mcap",
        mesh=trimesh.util.concatenate([halfpipe, *far]),
        region=region,
    )
    assert _rays(plain) == _rays(other)
    assert [c.fields["point"] for c in _kinds(plain, "contact")] == [
        c.fields["point"] for c in _kinds(other, "contact")
    ]


def test_the_6dof_arm_explores_a_shared_mesh(tmp_path: Path) -> None:
    arm = load_arm("arm6")
    mesh_path = shared_mesh("YcbMustardBottle.stl")
    session, planner = _session(tmp_path, str(mesh_path), "arm6", 5)
    contacts = _kinds(session, "contact")
    assert len(contacts) == 5
    assert any(c.fields["phase"] != "first" for c in _kinds(session, "choice"))
    # in 3-D, not in a plane
    points = np.array([c.fields["point"] for c in contacts])
    assert np.ptp(points[:, 1]) > 0.01 and planner.space.dim == 3 and arm.plane_normal is None


def _circle_posterior(left_only: bool) -> Posterior:
    """A planar posterior over a region holding a 4 cm cylinder's section, touched on its left half only."""
    region = Region(np.array([0.19, -0.05, 0.0]), np.array([0.31, 0.05, 0.11]))
    posterior = Posterior(Space.of(region, PLANAR))
    for a in np.radians([100, 130, 160, 190, 215]):
        n = np.array([np.cos(a), 0.0, np.sin(a)])
        posterior.add_contact(np.array([0.25, 0.0, 0.05]) + 0.04 * n, n)
    if not left_only:
        for a in np.radians([10, 40, 70, -20]):
            n = np.array([np.cos(a), 0.0, np.sin(a)])
            posterior.add_contact(np.array([0.25, 0.0, 0.05]) + 0.04 * n, n)
    return posterior


def test_the_acquisition_picks_the_uncertain_side() -> None:
    posterior = _circle_posterior(left_only=True)
    surface = predicted_surface(posterior, np.random.default_rng(0))
    empty = np.empty((0, 2))
    order, scores = scored(surface, posterior, History(posterior.points, empty, empty, np.empty((0, 3))), STRICT)
    best = posterior.space.to_base(surface.points[order[0]])[0]
    assert best[0] > 0.26  # right of the centre, where nothing was touched
    assert scores[0] > 2 * np.median(surface.std[surface.points[:, 0] < 0.24])
    # touched there too, the surface there is known: its std on the right arc is a fraction of what it was
    both = predicted_surface(_circle_posterior(left_only=False), np.random.default_rng(0))
    on_arc = np.abs(np.linalg.norm(both.points - [0.25, 0.05], axis=1) - 0.04) < 0.005
    right = on_arc & (both.points[:, 0] > 0.26) & (both.points[:, 1] > 0.03)
    assert right.sum() > 5 and both.std[right].max() < 0.3 * scores[0]


def test_a_miss_enters_the_model_as_free_space() -> None:
    region = Region(np.array([0.19, -0.05, 0.0]), np.array([0.31, 0.05, 0.11]))
    posterior = Posterior(Space.of(region, PLANAR))
    start, end = np.array([0.24, 0.0, 0.1]), np.array([0.26, 0.0, 0.01])
    along = posterior.space.to_model(start + np.linspace(0.4, 0.6, 5)[:, None] * (end - start))
    assert np.all(posterior(along) < 0)  # the prior: inside a sphere at the region's centre
    posterior.add_free(start, end)
    assert np.all(posterior(along) > 0)


def test_a_miss_after_an_unconfirmed_make_is_free_space_only_before_the_make() -> None:
    # the pad met something 30 mm along and went on into it: beyond that, the ray says nothing of free air
    region = Region(np.array([0.19, -0.05, 0.0]), np.array([0.31, 0.05, 0.11]))
    ray = ApproachRay(np.array([0.25, 0.0, 0.105]), np.array([0.0, 0.0, -1.0]), 0.09, 0.02)
    along = {}
    for made in (np.nan, 0.03):
        planner = ExplorePlanner(region, PLANAR, 5, seed=0)
        planner.next_ray([RayOutcome(Outcome.MISS, ray, 0, travelled=0.09, unconfirmed_at=made)], lambda *a, **k: None)
        along[made] = (ray.start[2] - planner.space.to_base(planner.posterior.free)[:, 2]).max()
    assert along[np.nan] > 0.08  # the whole ray, as far as it lies in the region
    assert 0.01 < along[0.03] < 0.03 - FREE_GAP + 1e-9


def test_a_rim_contact_turns_the_normal_beyond_the_bend_the_pad_reports() -> None:
    down = np.array([0.0, 0.0, -1.0])
    reported = np.array([np.sin(np.radians(40.0)), 0.0, np.cos(np.radians(40.0))])  # tilted toward +x
    likely = rim_normal(down, reported, np.radians(40.0))
    assert np.degrees(np.arccos(likely[2])) == pytest.approx(40.0 + np.degrees(RIM_BEYOND))
    assert likely[0] > reported[0] and abs(likely[1]) < 1e-12  # farther the same way, not sideways


@pytest.mark.parametrize(
    ("bend", "low", "high"), [(20.0, 19.0, 21.0), (40.0, 40.0 + 0.5 * np.degrees(RIM_BEYOND), 55.0)]
)
def test_the_posterior_takes_a_flat_contacts_normal_and_turns_a_rim_contacts_farther(bend, low, high) -> None:
    # a pad flat on the surface reports its normal; one on its rim (the spring at its 40 deg) a bend that
    # the surface exceeds: the model's normal there lies beyond it, the way the pad tilted
    arm = load_arm("arm6")
    planner = ExplorePlanner(Region(np.array([0.25, -0.07, 0.0]), np.array([0.39, 0.07, 0.1])), arm, 5, seed=0)
    ray = planner.next_ray([], lambda *a, **k: None)
    up = -ray.direction
    side = np.array([1.0, 0.0, 0.0]) - up[0] * up
    side /= np.linalg.norm(side)
    reported = np.cos(np.radians(bend)) * up + np.sin(np.radians(bend)) * side
    point = ray.point(0.05)
    planner.next_ray([RayOutcome(Outcome.CONTACT, ray, 0, 0.05, point=point, normal=reported)], lambda *a, **k: None)
    _, g = planner.posterior(planner.space.to_model(point), grad=True)
    g = g[0] / np.linalg.norm(g[0])
    assert low < np.degrees(np.arccos(g @ up)) < high
    assert g @ side > 0.9 * np.sin(np.radians(low)) and abs(g[1]) < 1e-6


def test_probes_score_none_once_every_probe_has_been_flown() -> None:
    posterior = _circle_posterior(left_only=True)
    empty = np.empty((0, 2))
    history = History(posterior.points, empty, empty, np.empty((0, 3)))
    rays = probe_rays(posterior.space, 0.02)
    assert probe_aims(rays, posterior, history, STRICT)  # the circle's top is crossed by probes from above
    assert probe_aims([], posterior, history, STRICT) == []  # a long session that has flown them all


def _record_cli(tmp_path: Path, *args: str):
    from click.testing import CliRunner

    from hapticli.cli.main import cli

    return CliRunner().invoke(cli, ["record", "-o", str(tmp_path / "s.mcap"), *args])


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--region", "0.2,-0.1,0,0.2,0.1,0.1"], "--region: the box is empty"),
        (["--region", "nan,-0.1,0,0.3,0.1,0.1"], "--region: 'nan'"),
        (["--region", "2,-0.1,0,2.5,0.1,0.1"], "--region: arm 'planar4' reaches none"),
        (["--until", "0"], "--until: must be a length > 0"),
        (["--explore", "0"], "--explore: must be at least 1"),
        (["--contacts", "4"], "--explore chooses its own rays"),
    ],
)
def test_bad_exploration_options_are_one_line_and_exit_2(tmp_path: Path, args: list[str], says: str) -> None:
    result = _record_cli(tmp_path, "--sim", "halfpipe", "--explore", "3", *args)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and says in lines[0], result.stderr
    assert not (tmp_path / "s.mcap").exists()


def test_a_region_without_an_object_ends_the_session_cleanly(tmp_path: Path) -> None:
    result = _record_cli(tmp_path, "--sim", "halfpipe", "--explore", "3", "--region", "0.05,-0.05,0,0.12,0.05,0.1")
    assert result.exit_code == 0, result.output
    assert "holds no object the arm can touch" in result.stderr
    session = load_session(tmp_path / "s.mcap")
    assert not _kinds(session, "contact") and len(_kinds(session, "miss")) == len(_kinds(session, "choice")) > 0
    assert "holds no object" in _kinds(session, "explored")[0].fields["reason"]
    assert session.events[-1].kind == "end"


def test_in_the_plane_no_target_goes_near_a_rim_contact_until_nothing_else_is_left() -> None:
    # a contact made on the pad's rim marks an edge the rim caught: under the strict clearances the planar
    # planner keeps RIM_RADIUS off it; the relaxed ones (when nothing else is left) and the std that decides
    # --until do not
    posterior = _circle_posterior(left_only=True)
    surface = predicted_surface(posterior, np.random.default_rng(0))
    empty = np.empty((0, 2))
    plain = History(posterior.points, empty, empty, np.empty((0, 3)))
    best = surface.points[scored(surface, posterior, plain, STRICT)[0][0]]
    rim = History(posterior.points, empty, empty, np.empty((0, 3)), rims=best[None])
    strict, relaxed = (surface.points[scored(surface, posterior, rim, c)[0]] for c in (STRICT, RELAXED))
    assert np.linalg.norm(strict - best, axis=1).min() > RIM_RADIUS[2]
    assert np.linalg.norm(relaxed - best, axis=1).min() < RIM_RADIUS[2]
    assert open_std(surface, posterior, rim) == open_std(surface, posterior, plain)


def test_the_planner_remembers_the_contacts_made_on_the_rim() -> None:
    region = Region(np.array([0.19, -0.05, 0.0]), np.array([0.31, 0.05, 0.11]))
    planner = ExplorePlanner(region, PLANAR, 5, seed=0)
    ray = planner.next_ray([], lambda *a, **k: None)
    point, outcomes = ray.point(0.05), []
    for i, bend in enumerate((20.0, 40.0)):  # flat, then at the spring's limit
        turn = Rotation.from_rotvec(np.radians(bend) * PLANAR.plane_normal)
        outcomes.append(RayOutcome(Outcome.CONTACT, ray, i, 0.05, point=point, normal=turn.apply(-ray.direction)))
        planner.next_ray(outcomes, lambda *a, **k: None)
        assert len(planner.history.rims.reshape(-1, 2)) == i
