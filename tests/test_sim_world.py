"""The simulated pad touching surfaces: tilt to the normal, clamped tilt, arc shift, impact spike."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from hapticli.config.arm import load_arm
from hapticli.kinematics.chain import forward, inverse
from hapticli.kinematics.spring import face_direction
from hapticli.sim.config import load_sim_config
from hapticli.sim.objects import extrude_profile, place_on_table
from hapticli.sim.world import World

DT = 0.01
X = 0.22  # where the planar arm comes down onto the test objects
L = 0.015


@pytest.fixture(scope="module")
def arm():
    return load_arm("planar4")


@pytest.fixture(scope="module")
def exact_sim():
    return load_sim_config(None, 0, {"arm": {"link_length_error_std": 0.0}})


def wedge(slope_deg: float):
    """A block whose top rises towards +x at `slope_deg`, 0.05 m high under x = X."""
    k = np.tan(np.radians(slope_deg))
    profile = np.array([[-0.05, 0.0], [0.05, 0.0], [0.05, 0.05 + 0.05 * k], [-0.05, 0.05 - 0.05 * k]])
    return place_on_table(extrude_profile(profile), [X, 0.0]), np.array(
        [-np.sin(np.radians(slope_deg)), 0.0, np.cos(np.radians(slope_deg))]
    )


def descend(arm, world, start_gap, speed, steps, lift_after=None):
    """Fingertip straight down onto the surface under x = X, starting `start_gap` above first touch."""
    z0 = 0.05 + L + start_gap
    q = None
    states = []
    for k in range(steps):
        t = k * DT
        down = t if lift_after is None or k <= lift_after else 2 * lift_after * DT - t
        z = z0 - speed * down
        q = inverse(arm, np.array([X, 0.0, z]), np.array([0.0, 0.0, -1.0]), q)
        states.append(world.step(t, q))
    return states


@pytest.mark.parametrize("slope", [10.0, 25.0, 35.0])
def test_pad_lies_flat_on_a_face_within_max_bend(arm, exact_sim, slope):
    mesh, n = wedge(slope)
    world = World(arm, exact_sim, exact_sim.rng(), mesh=mesh)
    states = descend(arm, world, 0.003, 0.02, 30)
    touching = [s for s in states if s.in_contact]
    assert touching and not states[0].in_contact
    s = touching[-1]
    assert not s.clamped
    np.testing.assert_allclose(face_direction(arm.sensor, s.R_sensor), -n, atol=1e-9)
    np.testing.assert_allclose(s.contact_normal, n, atol=1e-12)
    assert np.linalg.norm(s.bend) == pytest.approx(np.radians(slope), abs=1e-9)
    # the pad centre is the contact point and lies on the face (plane through (X, 0.05) with normal n)
    np.testing.assert_allclose(s.contact_point, s.position, atol=1e-15)
    assert n @ (s.contact_point - [X, 0.0, 0.05]) == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < s.compression < exact_sim.spring.max_compression


def test_face_beyond_max_bend_gives_the_clamped_wrong_normal(arm, exact_sim):
    mesh, n = wedge(55.0)
    world = World(arm, exact_sim, exact_sim.rng(), mesh=mesh)
    states = descend(arm, world, 0.012, 0.02, 40)  # the rim reaches a steep face early
    assert not states[0].in_contact
    s = [s for s in states if s.in_contact][-1]
    assert s.clamped and s.compression < exact_sim.spring.max_compression
    assert np.linalg.norm(s.bend) == pytest.approx(arm.sensor.max_bend, abs=1e-12)
    reported = -face_direction(arm.sensor, s.R_sensor)
    assert np.degrees(np.arccos(reported @ n)) == pytest.approx(55.0 - 40.0, abs=1e-6)
    np.testing.assert_allclose(s.contact_normal, n, atol=1e-12)  # the truth is still the face's normal
    # resting on the rim: the contact point is the arm's pad_radius from the pad centre, on the face
    rim = np.linalg.norm(s.contact_point - s.position)
    assert rim == pytest.approx(arm.sensor.pad_radius, rel=1e-9)
    assert n @ (s.contact_point - [X, 0.0, 0.05]) == pytest.approx(0.0, abs=1e-9)
    assert world.completed_contacts()[0].clamped


def test_the_rim_lies_where_the_arm_files_pad_radius_says(arm, exact_sim):
    smaller = replace(arm, sensor=replace(arm.sensor, pad_radius=0.005))
    mesh, n = wedge(55.0)
    world = World(smaller, exact_sim, exact_sim.rng(), mesh=mesh)
    s = [s for s in descend(smaller, world, 0.012, 0.02, 40) if s.in_contact][-1]
    assert s.clamped and np.linalg.norm(s.contact_point - s.position) == pytest.approx(0.005, rel=1e-9)
    assert n @ (s.contact_point - [X, 0.0, 0.05]) == pytest.approx(0.0, abs=1e-9)


def test_lateral_shift_grows_with_bend(arm, exact_sim):
    shifts = []
    for slope in (10.0, 20.0, 30.0):
        mesh, _ = wedge(slope)
        world = World(arm, exact_sim, exact_sim.rng(), mesh=mesh)
        s = [s for s in descend(arm, world, 0.002, 0.02, 20) if s.in_contact][-1]
        R_tip, p_tip = s.tip_R, s.tip_position
        d = s.position - p_tip
        lateral = np.linalg.norm(d - (d @ R_tip[:, 2]) * R_tip[:, 2])
        arc = L - s.compression
        theta = np.radians(slope)
        assert lateral == pytest.approx(arc * (1 - np.cos(theta)) / theta, rel=1e-6)
        shifts.append(lateral)
    assert shifts[0] < shifts[1] < shifts[2]
    assert shifts[2] > 1e-3  # millimetres at 30 degrees: the error the paper saw on the stair tops


def test_impact_spike_grows_with_approach_speed(arm, exact_sim):
    peaks = []
    for speed in (0.01, 0.02, 0.04):
        mesh, _ = wedge(0.0)
        world = World(arm, exact_sim, exact_sim.rng(), mesh=mesh)
        states = descend(arm, world, speed * 0.095, speed, 14)  # touches 5 ms before the sample at 0.10 s
        free = [s for s in states if not s.in_contact]
        first = next(s for s in states if s.in_contact)
        assert first.t == pytest.approx(0.10)
        assert world.completed_contacts()[0].t_make == pytest.approx(0.095, abs=1e-6)
        assert max(np.linalg.norm(s.linear_acceleration) for s in free) < 0.01  # steady approach: no swing
        sp = exact_sim.spring
        ring = np.exp(-0.005 / sp.ringing_decay_s) * np.cos(2 * np.pi * sp.ringing_hz * 0.005)
        expected = sp.impact_gain * speed * ring
        np.testing.assert_allclose(first.linear_acceleration, [0.0, 0.0, expected], rtol=1e-3, atol=1e-6)
        peaks.append(float(np.linalg.norm(first.linear_acceleration)))
    assert peaks[0] < peaks[1] < peaks[2]


def test_break_is_recorded_and_the_spring_straightens(arm, exact_sim):
    mesh, _ = wedge(30.0)
    world = World(arm, exact_sim, exact_sim.rng(), mesh=mesh)
    states = descend(arm, world, 0.002, 0.02, 60, lift_after=25)
    gt = world.completed_contacts()
    assert len(gt) == 1 and gt[0].t_make < gt[0].t_break < 0.6
    assert gt[0].t_break == pytest.approx(2 * 25 * DT - gt[0].t_make, abs=1e-9)  # the motion is symmetric
    after = [s for s in states if s.t > gt[0].t_break]
    angles = [np.linalg.norm(s.bend) for s in after]
    assert not any(s.in_contact for s in after)
    tau = exact_sim.spring.release_time_s
    expected = [np.radians(30.0) * np.exp(-(s.t - gt[0].t_break) / tau) for s in after]
    np.testing.assert_allclose(angles, expected, rtol=1e-6)
    assert len(after) > 10 and angles[-1] < 0.05 * angles[0]


def test_true_arm_has_seeded_link_errors(arm):
    sim = load_sim_config(None, 7)
    w1, w2 = World(arm, sim, sim.rng()), World(arm, sim, sim.rng())
    other = World(arm, load_sim_config(None, 8), load_sim_config(None, 8).rng())
    q = np.array([1.2, -1.0, -0.4, 1.8])
    p_nom = forward(arm, q)[1]
    p1, p2, p3 = (forward(w.true_arm, q)[1] for w in (w1, w2, other))
    np.testing.assert_array_equal(p1, p2)
    assert 1e-5 < np.linalg.norm(p1 - p_nom) < 0.01
    assert np.linalg.norm(p3 - p1) > 1e-6
    assert w1.mesh.is_watertight and w1.mesh.bounds[0][0] == pytest.approx(0.25 - 0.075)


def test_a_pad_that_cannot_settle_on_a_side_face_rests_on_the_edge_above_it(arm, exact_sim):
    """Finger tilted 30 degrees from vertical against the vertical side of a block 0.05 m high. Low on the
    side the pad rests on its rim there, tilt clamped. 5 mm below the top a pad settled on the side
    would hang past the edge, so its rim meets the top face by the edge first and rests there unbent."""
    block = place_on_table(extrude_profile(np.array([[-0.05, 0], [0.05, 0], [0.05, 0.05], [-0.05, 0.05]])), [X, 0.0])
    d = np.array([-np.sin(np.radians(30)), 0.0, -np.cos(np.radians(30))])
    states = {}
    for z_hit in (0.045, 0.02):
        world = World(arm, exact_sim, exact_sim.rng(), mesh=block)
        states[z_hit] = world.step(0.0, inverse(arm, np.array([X + 0.05, 0.0, z_hit]) - 0.016 * d, d))
    low, high = states[0.02], states[0.045]
    assert low.in_contact and low.clamped and not low.on_edge
    assert low.contact_point[0] == pytest.approx(X + 0.05, abs=1e-9) and low.contact_point[2] < 0.05
    assert high.in_contact and high.on_edge and not high.clamped
    assert high.contact_point[2] == pytest.approx(0.05, abs=1e-12) and X + 0.04 < high.contact_point[0] < X + 0.05
    assert abs(high.contact_point[1]) < 1e-12  # the middle of the rim's points on the face, in the arm's plane
    # held at one side, the pad bends its face towards it (still within max bend, its arc unshortened), so
    # it reports a normal turned from the approach away from the held side
    assert 0.0 < np.linalg.norm(high.bend) < arm.sensor.max_bend and high.compression == pytest.approx(0.0, abs=1e-12)
    side = high.contact_point - high.position
    reported = -face_direction(arm.sensor, high.R_sensor)
    assert (reported + d) @ side < -0.1 * np.linalg.norm(side) * np.linalg.norm(reported + d)
    np.testing.assert_allclose(high.contact_normal, [0.0, 0.0, 1.0], atol=1e-12)


def step_block(height: float = 0.03):
    """Two steps: x < X the table-high block is `height` + 0.02 m tall, x >= X only 0.02 m."""
    profile = np.array([[-0.05, 0], [0.05, 0], [0.05, 0.02], [0.0, 0.02], [0.0, 0.02 + height], [-0.05, 0.02 + height]])
    return place_on_table(extrude_profile(profile), [X, 0.0])


@pytest.mark.parametrize("dx", [0.004, 0.012])
def test_a_pad_coming_down_by_a_riser_rests_on_its_edge_when_its_rim_is_over_it(arm, exact_sim, dx):
    """Straight down onto the lower step, dx from the riser: within the pad's radius the rim lands on the
    upper step's edge first (the axis alone would have passed it by), beyond it the pad lies on the step.
    Pressed on, the pad on the edge bends up to max bend before its spring shortens."""
    world = World(arm, exact_sim, exact_sim.rng(), mesh=step_block())
    q, states = None, []
    for k in range(400):  # from 5 cm over the lower step at 0.02 m/s, on 12 mm past the first touch
        q = inverse(arm, np.array([X + dx, 0.0, 0.02 + L + 0.05 - 0.0002 * k]), np.array([0.0, 0.0, -1.0]), q)
        states.append(world.step(k * DT, q))
        if len([s for s in states if s.in_contact]) == 60:
            break
    touching = [s for s in states if s.in_contact]
    assert len(touching) == 60 and all(s.in_contact for s in states[-60:])
    truth = world.completed_contacts()[0]
    if dx < arm.sensor.pad_radius:
        assert all(s.on_edge for s in touching) and truth.on_edge and not truth.clamped
        assert truth.point[2] == pytest.approx(0.05, abs=1e-12) and X - arm.sensor.pad_radius < truth.point[0] <= X
        bends = np.array([np.linalg.norm(s.bend) for s in touching])
        compression = np.array([s.compression for s in touching])
        assert np.all(np.diff(bends) >= -1e-12) and bends[-1] == pytest.approx(arm.sensor.max_bend, abs=1e-12)
        assert np.all(compression[bends < arm.sensor.max_bend - 1e-9] < 1e-12) and compression[-1] > 0.001
        assert touching[-1].clamped and not touching[0].clamped
    else:
        assert not any(s.on_edge for s in touching) and not truth.on_edge
        assert truth.point[2] == pytest.approx(0.02, abs=1e-12)
        assert truth.point[0] == pytest.approx(X + dx, abs=1e-3)


def test_on_a_low_step_the_far_side_of_the_rim_comes_down_onto_the_lower_face(arm, exact_sim):
    """A 4 mm step under the pad: held at the upper edge, the pad bends only until its far side rests on the
    lower step (asin(4 mm / the held chord's distance across the pad)), then its spring shortens; it never
    tilts into the step."""
    world = World(arm, exact_sim, exact_sim.rng(), mesh=step_block(0.004))
    q, touching = None, []
    for k in range(400):
        q = inverse(arm, np.array([X + 0.004, 0.0, 0.024 + L + 0.03 - 0.0002 * k]), np.array([0.0, 0.0, -1.0]), q)
        s = world.step(k * DT, q)
        if s.in_contact:
            touching.append(s)
        if len(touching) == 50:
            break
    held = world.completed_contacts()[0].point
    assert all(s.on_edge for s in touching) and held[2] == pytest.approx(0.024)
    last = touching[-1]
    r = X + 0.004 - held[0]  # the rim is held at the middle of the chord on the upper step
    assert arm.sensor.pad_radius / 2 < r < arm.sensor.pad_radius
    assert np.linalg.norm(last.bend) == pytest.approx(np.arcsin(0.004 / (2 * r)), abs=1e-6)
    assert not last.clamped and last.compression > 0.002
    far = 2 * last.position - last.contact_point  # the rim's far side, through the pad's centre
    assert far[2] == pytest.approx(0.02, abs=0.001)


def test_on_a_smooth_convex_surface_the_pad_settles_on_its_centre_as_before(arm, exact_sim):
    """A tilted approach onto the sphere: the rim reaches the surface before the centre's axis does, but it
    is below the plane the pad settles on, so every contact is the tilted pad's centre, never an edge."""
    centre, radius = np.array([X, 0.0, 0.05]), 0.05
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=radius).apply_translation(centre)
    world = World(arm, exact_sim, exact_sim.rng(), mesh=sphere)
    for a in np.radians([-35.0, -15.0, 15.0, 35.0]):
        n = np.array([np.sin(a), 0.0, np.cos(a)])
        tilt = np.array([np.sin(a + 0.3), 0.0, np.cos(a + 0.3)])  # 17 degrees off the normal
        q, s = None, None
        for k in range(200):
            q = inverse(arm, centre + radius * n + tilt * (L + 0.01 - 0.0002 * k), -tilt, q)
            s = world.step(k * DT, q)
            if s.in_contact:
                break
        assert s.in_contact and not s.on_edge and not s.clamped


@pytest.mark.parametrize("angle_deg", [-30.0, 0.0, 30.0])
def test_the_halfpipe_dent_gives_the_circle_normal_and_a_point_on_it(arm, angle_deg):
    sim = load_sim_config(None, 0, {"arm": {"link_length_error_std": 0.0}, "object": {"name": "halfpipe"}})
    world = World(arm, sim, sim.rng())
    a = np.radians(angle_deg)
    centre = np.array([0.25, 0.0, 0.08])  # the dent's axis: radius 0.05 below the top at the object's x
    n = np.array([-np.sin(a), 0.0, np.cos(a)])  # pointing at the axis, out of the material
    surface = centre - 0.05 * n
    q = None
    for k in range(150):  # along -n from 10 mm off at 0.02 m/s
        q = inverse(arm, surface + n * (L + 0.01 - 0.0002 * k), -n, q)
        s = world.step(k * DT, q)
        if s.in_contact:
            break
    assert s.in_contact and not s.clamped
    reported = -face_direction(arm.sensor, s.R_sensor)
    assert np.degrees(np.arccos(np.clip(reported @ n, -1, 1))) < 0.4  # a facet of the 256-gon
    truth = world.completed_contacts()[0]
    assert np.linalg.norm(truth.point[[0, 2]] - centre[[0, 2]]) == pytest.approx(0.05, abs=5e-5)
    assert np.linalg.norm(truth.point - surface) < 1e-3


def test_cached_surface_queries_find_what_a_search_of_every_triangle_finds() -> None:
    """Surface keeps the triangles near the last query box; along a wandering path of segment and point
    queries (boxes inside, across and outside the cached one) it must return exactly the brute-force sets."""
    from hapticli.sim.objects import object_mesh
    from hapticli.sim.surface import Surface

    mesh = object_mesh("halfpipe")
    surface = Surface(mesh)
    rng = np.random.default_rng(3)
    lo_all, hi_all = mesh.bounds
    p = rng.uniform(lo_all, hi_all)
    for _ in range(400):
        p = np.clip(p + rng.normal(0.0, 0.004, 3), lo_all - 0.02, hi_all + 0.02)  # mm steps, now and then beyond
        d = rng.normal(size=3)
        lo, hi = np.minimum(p, p + 0.05 * d), np.maximum(p, p + 0.05 * d)
        brute = np.flatnonzero(((surface.lo <= hi) & (surface.hi >= lo)).all(axis=1))
        np.testing.assert_array_equal(surface._overlapping("segment", lo, hi), brute)
        near = np.flatnonzero(((surface.lo <= p + 0.002) & (surface.hi >= p - 0.002)).all(axis=1))
        np.testing.assert_array_equal(surface._overlapping("point", p - 0.002, p + 0.002), near)


def test_segment_queries_agree_with_trimesh_and_never_slip_through_a_shared_edge() -> None:
    """The compiled segment test against trimesh's ray intersector (nearest hit from outside the object),
    and straight down through the diagonal two top triangles of a box share: rounding must not put the
    hit just outside both (it did once: a pad descending there fell through the box)."""
    from trimesh.ray.ray_triangle import RayMeshIntersector

    from hapticli.sim.objects import object_mesh
    from hapticli.sim.surface import Surface

    mesh = object_mesh("halfpipe")
    surface = Surface(mesh)
    rng = np.random.default_rng(5)
    lo, hi = mesh.bounds
    origins = np.column_stack(
        [rng.uniform(lo[0], hi[0], 300), rng.uniform(lo[1], hi[1], 300), np.full(300, hi[2] + 0.03)]
    )
    dirs = np.column_stack([rng.normal(0.0, 0.3, (300, 2)), -np.ones(300)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    points, index_ray, _ = RayMeshIntersector(mesh).intersects_location(origins, dirs, multiple_hits=True)
    hits = 0
    for i, (o, d) in enumerate(zip(origins, dirs, strict=True)):
        dist = np.linalg.norm(points[index_ray == i] - o, axis=1)
        expected = dist.min() if len(dist) and dist.min() <= 0.1 else None
        got = surface.first_hit(o, d, 0.1)
        assert (got is None) == (expected is None)
        if got is not None:
            hits += 1
            assert got[0] == pytest.approx(expected, abs=1e-9)
    assert hits > 100

    box, _ = wedge(0.0)
    top = box.faces[box.face_normals[:, 2] > 0.99]
    shared = np.intersect1d(top[0], top[1])  # the diagonal's two vertices
    assert len(shared) == 2
    box_surface = Surface(box)
    a, b = box.vertices[shared]
    for f in np.linspace(0.0, 1.0, 201)[1:-1]:
        for tilt in (-2e-16, 0.0, 1.7225464241988333e-16):  # what IK leaves of a vertical finger
            for z in (-1.0, -0.9999999999999998):
                origin = a + f * (b - a) + np.array([0.0, 0.0, 0.0344])
                hit = box_surface.first_hit(origin, np.array([tilt, 0.0, z]), 0.066)
                assert hit is not None and hit[0] == pytest.approx(0.0344, abs=1e-12)
