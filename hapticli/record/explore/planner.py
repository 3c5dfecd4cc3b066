"""`record --explore N`: a RaySource that chooses every next ray from the GPIS posterior of what it found.

The planner is handed the region, the arm and, ray by ray, the outcomes so far -- nothing else: no mesh,
no simulator (this package imports neither, tests/test_record_explore.py checks it), so it explores a
simulated object exactly as it would a real one. The loop, one step per Recorder call of next_ray:

1. The outcomes since the last call enter the posterior (posterior.py): a contact as its point and normal
   (the tool's own estimate, RayOutcome.point/normal), the free air a ray crossed as positive values; an
   unreachable ray's target is remembered so that nothing near it is tried again.
2. Stop after `touches` contacts, after MAX_RAYS(touches) rays of any outcome (so that a session always
   ends), or when there is nothing left to try.
3. While first touches are left (first.py: from above and from the sides, chosen from the region alone),
   the next reachable one; a region in which all of them miss holds no object the arm can touch: stop.
4. Otherwise the predicted surface (surface.py) and its largest posterior std: below `until`, stop; else
   the best-scored rays (acquisition.py) are tested by inverse kinematics until one is reachable.

Each choice is an event 'choice' in the session (score, the target's std, the surface's largest std, the
number of candidates), and the end an event 'explored' with the reason, also reported on stderr: the
session says why the arm went where it went and why it stopped. The events are written through the sink
the Recorder hands to next_ray (RaySource), so a fixed Plan and this planner share one loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.record.explore.acquisition import History, surface_aims
from hapticli.record.explore.aim import Aim
from hapticli.record.explore.first import first_aims
from hapticli.record.explore.posterior import FREE_GAP, Posterior
from hapticli.record.explore.probes import probe_aims, probe_rays
from hapticli.record.explore.region import Region
from hapticli.record.explore.space import Space
from hapticli.record.explore.surface import Surface, predicted_surface
from hapticli.record.plan import DEFAULT_APPROACH_SPEED, SAFE_MARGIN, ApproachRay
from hapticli.record.rays import EventSink, Outcome, RayOutcome
from hapticli.record.reach import Reach

REACH_TRIES = 40  # rays tested by inverse kinematics per choice before giving up


def max_rays(touches: int) -> int:
    """Rays of any outcome after which a session ends, however few contacts it made."""
    return 3 * touches + 10


class ExplorePlanner:
    """Chooses each next ray from the posterior of the outcomes so far (a RaySource)."""

    def __init__(
        self,
        region: Region,
        arm: ArmConfig,
        touches: int,
        *,
        until: float | None = None,
        approach_speed: float = DEFAULT_APPROACH_SPEED,
        seed: int = 0,
        report: Callable[[str], None] | None = None,
    ) -> None:
        if touches < 1:
            raise InputError(f"touches: must be at least 1, got {touches}")
        if until is not None and not (np.isfinite(until) and until > 0):
            raise InputError(f"until: must be a length > 0, got {until}")
        self.region, self.arm, self.touches, self.until, self.speed = region, arm, touches, until, approach_speed
        self.report = report or (lambda _line: None)
        self.space = Space.of(region, arm)
        self.reach = Reach(arm)
        self.rng = np.random.default_rng(seed)
        self.first = [
            [aim for aim in group if self.reach.reaches(aim.ray, aim.target)]
            for group in first_aims(self.space, approach_speed)
        ]
        self.first = [group[0] for group in self.first if group]
        if not self.first:
            raise InputError(f"region: arm '{arm.name}' reaches none of the first touches of the box {region.text()} m")
        self.posterior = Posterior(self.space)
        self.probes = probe_rays(self.space, approach_speed)
        self.history = History(*(np.empty((0, self.space.dim)) for _ in range(3)))
        self._aims: list[Aim] = []  # every ray handed out, by its number
        self._seen = 0  # outcomes already in the posterior
        self._contacts = 0
        until_text = "" if until is None else f", until the surface std < {until * 1000:g} mm"
        self.origin = f"exploration of the region {region.text()} m for {touches} touches (seed {seed}{until_text})"
        self.end_reason = ""

    @property
    def planned(self) -> int:
        return max_rays(self.touches)

    def travel_height(self) -> float:
        """Above the region's top: nothing the planner does not know of stands higher."""
        return float(self.region.hi[2] + SAFE_MARGIN)

    def next_ray(self, outcomes: Sequence[RayOutcome], events: EventSink) -> ApproachRay | None:
        """The next ray, chosen from every outcome so far, or None (the reason is in the session)."""
        for outcome in outcomes[self._seen :]:
            self._observe(outcome)
        self._seen = len(outcomes)
        if self._contacts >= self.touches:
            return self._end(events, f"{self._contacts} touches made")
        if len(outcomes) >= self.planned:
            return self._end(events, f"{len(outcomes)} rays tried (the most for {self.touches} touches)")
        if self.first:
            return self._choose(events, self.first.pop(0), None, 0)
        if self._contacts == 0:
            return self._end(
                events, f"every first touch missed: the region {self.region.text()} m holds no object the arm can touch"
            )
        surface = predicted_surface(self.posterior, self.rng)
        if self.until is not None and len(surface.std) and surface.max_std < self.until:
            return self._end(
                events, f"the surface std {surface.max_std * 1000:.2f} mm is below {self.until * 1000:g} mm"
            )
        tries = 0
        found = list(surface_aims(surface, self.posterior, self.history, self.arm, self.speed, self.travel_height()))
        found += probe_aims(self.probes, self.posterior, self.history)
        for aim in sorted(found, key=lambda a: -a.score):
            if not self.history.far_from_failed(self.space.to_model(aim.target))[0]:
                continue  # near a target that just proved out of reach: no IK needed to know
            if tries >= REACH_TRIES:
                break
            tries += 1
            if self._reachable(aim):
                if aim.phase == "probe":
                    self.probes = [ray for ray in self.probes if ray is not aim.ray]
                return self._choose(events, aim, surface, tries)
            self.history.failed = np.vstack([self.history.failed, self.space.to_model(aim.target)])
        return self._end(events, "no reachable candidate is left on the predicted surface")

    def _reachable(self, aim: Aim) -> bool:
        """Inverse kinematics along the ray and above its start, where the travel comes down."""
        return self.reach.reaches(aim.ray, aim.target) and self.reach.reaches_from_above(aim.ray, self.travel_height())

    def _observe(self, outcome: RayOutcome) -> None:
        """One outcome into the posterior and the history."""
        history, space = self.history, self.space
        if outcome.kind is Outcome.UNREACHABLE:
            history.failed = np.vstack([history.failed, space.to_model(self._aims[outcome.index].target)])
            return
        start, end = outcome.free_segment()
        if outcome.kind is Outcome.CONTACT and outcome.point is not None:
            self._contacts += 1
            if outcome.travelled > FREE_GAP:
                self.posterior.add_free(start, outcome.ray.point(outcome.travelled - FREE_GAP))
            self.posterior.add_contact(outcome.point, outcome.normal)
            history.touched = np.vstack([history.touched, space.to_model(outcome.point)])
        elif outcome.kind is Outcome.MISS:
            self.posterior.add_free(start, end)
        history.crossed = self.posterior.free

    def _choose(self, events: EventSink, aim: Aim, surface: Surface | None, tried: int) -> ApproachRay:
        """Record why this ray, and hand it out."""
        i = self._seen
        fields = {"ray": i, **aim.fields(), "tried": tried}
        text = f"ray {i}: {aim.phase} touch toward {np.round(aim.target, 3).tolist()} m"
        if surface is not None:
            fields |= {"surface_std": surface.max_std, "candidates": len(surface.std)}
            text += f", std {aim.std * 1000:.1f} mm there, surface std up to {surface.max_std * 1000:.1f} mm"
        events("choice", text, **fields)
        self._aims.append(aim)
        return aim.ray

    def _end(self, events: EventSink, reason: str) -> None:
        self.end_reason = reason
        events("explored", f"exploration done: {reason}", reason=reason, contacts=self._contacts, rays=self._seen)
        self.report(f"record: exploration done: {reason}")
        return None
