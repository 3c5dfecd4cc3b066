"""Nested cells (a study's `nested = true`): which rays of a session belong to a smaller spread plan, and
which ray each detected contact was made on."""

from __future__ import annotations

import numpy as np

from hapticli.config.arm import load_arm
from hapticli.record.spread import spread_rays
from hapticli.session.events import Event
from hapticli.sim.config import load_sim_config
from hapticli.sim.world import object_in_base
from hapticli.study.nesting import contact_rays, nested_rays


def test_nested_rays_are_the_session_plan_numbers_of_the_smaller_plans_rays() -> None:
    arm = load_arm("planar4")
    mesh = object_in_base(load_sim_config(None, overrides={"object": {"name": "stairs"}}))
    big, small = spread_rays(mesh, arm, 40), spread_rays(mesh, arm, 12)
    index = nested_rays(big, small)
    assert len(index) == 12 and np.all(np.diff(index) > 0)
    assert {tuple(big.rays[i].start) for i in index} == {tuple(r.start) for r in small.rays}


def test_contacts_belong_to_the_ray_whose_approach_came_last_before_them() -> None:
    events = [
        Event(0.0, "start", "plan"),
        Event(1.0, "approach", "ray 0: at its start [0.1, 0.0, 0.1] m", {"ray": 0}),
        Event(2.0, "contact", "ray 0: contact made", {"ray": 0}),
        Event(3.0, "unreachable", "ray 1: no straight travel", {"ray": 1}),
        Event(4.0, "approach", "ray 2: at its start [0.2, 0.0, 0.1] m", {"ray": 2}),
        Event(9.0, "approach", "ray 3: at its start [0.3, 0.0, 0.1] m", {"ray": 3}),
    ]
    t = np.array([0.5, 1.0, 2.2, 4.5, 8.9, 9.5])
    np.testing.assert_array_equal(contact_rays(events, t), [-1, 0, 0, 2, 2, 3])
