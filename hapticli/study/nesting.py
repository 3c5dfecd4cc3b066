"""Smaller spread plans scored inside a larger session: which rays they share, which contacts are theirs.

spread_rays picks rays one at a time and only then orders them for travel, so the rays of an n-ray plan
are the first n it picks for any larger count: an n-contact cell can be scored on the contacts a larger
session made on those rays, without a session of its own (a study's `nested = true`).
"""

from __future__ import annotations

import numpy as np

from hapticli.record.plan import Plan
from hapticli.session.events import Event


def nested_rays(session_plan: Plan, smaller: Plan) -> np.ndarray:
    """Numbers (in the session's plan, which is in travel order) of the rays of a smaller spread plan."""
    starts = np.array([r.start for r in session_plan.rays])
    index = [int(np.flatnonzero((starts == r.start).all(axis=1))[0]) for r in smaller.rays]
    return np.array(sorted(index))


def contact_rays(events: list[Event], t: np.ndarray) -> np.ndarray:
    """The ray each contact time belongs to: the one whose 'approach' event (its field `ray`) came last
    before it (-1 before the first)."""
    approaches = [(e.t, int(e.fields["ray"])) for e in events if e.kind == "approach"]
    times = np.array([a[0] for a in approaches])
    rays = np.array([a[1] for a in approaches] + [-1])
    return rays[np.searchsorted(times, t, side="right") - 1]
