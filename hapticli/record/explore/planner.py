"""`record --explore N`: a RaySource that chooses every next ray from the GPIS posterior of what it found.

The planner is handed the region, the arm and, ray by ray, the outcomes so far -- nothing else: no mesh,
no simulator (this package imports neither, tests/test_record_explore.py checks it), so it explores a
simulated object exactly as it would a real one. The loop, one step per Recorder call of next_ray:

1. The outcomes since the last call enter the posterior (posterior.py): a contact as its point and normal
   (the tool's own estimate, RayOutcome.point/normal; when the spring bent to its limit, the pad lies on
   its rim and reports the limit's normal: then a normal turned farther, held loosely), the free air a
   ray crossed as positive values. A ray that could not be reached is remembered with its direction, so
   that none like it is tried again.
2. Stop after `touches` contacts, after max_rays(touches) rays of any outcome (so that a session always
   ends), or when there is nothing left to try.
3. While first touches are left (first.py: from above and from the sides, chosen from the region alone),
   the next reachable one; a region in which all of them miss holds no object the arm can touch: stop.
4. Otherwise the predicted surface (surface.py) and its largest posterior std where a touch may still go:
   below `until`, stop. Else the rays onto the best candidates of the predicted surface (acquisition.py)
   and the probes from above (probes.py), merged best first by score, are tested by inverse kinematics
   (at most REACH_TRIES) until one is reachable; first those that keep the STRICT clearances from the
   predicted object, then, when none does, the RELAXED ones.

Each choice is an event 'choice' in the session (its score, the target's std, the surface's largest std,
the number of surface points), the end an event 'explored' with the reason, which is also reported on
stderr: the session says why the arm went where it went and why it stopped. The events go through the
sink the Recorder hands to next_ray (RaySource), so a fixed Plan and this planner share one loop.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.record.explore.acquisition import RELAXED, STRICT, Clearances, History, open_std, surface_aims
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

RIM_MARGIN = np.radians(3.0)  # a contact's bend this close to the spring's maximum: the pad is on its rim
REACH_TRIES = 40  # rays tested by inverse kinematics per choice before giving up
# On its rim the pad reports the spring's maximum bend, not the surface: the surface turns farther from the
# approach than that, the way the pad tilted. The model takes a normal RIM_BEYOND beyond the bend the pad
# reports, held loosely (RIM_NORMAL_NOISE per component against the hyper's 0.05 for a normal measured flat),
# so that the next rays near it come in closer to the surface's normal and land flat (without it the normal
# there was the prior's and the neighbours', and the next ray there landed on the rim again).
RIM_BEYOND = np.radians(10.0)
RIM_NORMAL_NOISE = 0.2


def rim_normal(direction: np.ndarray, reported: np.ndarray, max_bend: float) -> np.ndarray:
    """The likelier surface normal (3,) under a pad on its rim: the approach `direction` (3,) reversed and
    turned max_bend + RIM_BEYOND toward the normal the pad reports (3,)."""
    axis = np.cross(-direction, reported)
    axis /= max(float(np.linalg.norm(axis)), 1e-12)
    return Rotation.from_rotvec((max_bend + RIM_BEYOND) * axis).apply(-direction)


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
            raise InputError.naming(f"{{touches}}: must be at least 1, got {touches}")
        if until is not None and not (np.isfinite(until) and until > 0):
            raise InputError.naming(f"{{until}}: must be a length > 0, got {until} m")
        self.region, self.arm, self.touches, self.until, self.speed = region, arm, touches, until, approach_speed
        self.report = report or (lambda _line: None)
        self.space = Space.of(region, arm)
        self.reach = Reach(arm)
        self.rng = np.random.default_rng(seed)
        groups = [[aim for aim in group if self._reachable(aim)] for group in first_aims(self.space, approach_speed)]
        self.first = [group[0] for group in groups if group]
        if not self.first:
            raise InputError.naming(
                f"{{region}}: arm '{arm.name}' reaches none of the first touches of the box {region.text()} m"
            )
        self.posterior = Posterior(self.space)
        self.probes = probe_rays(self.space, approach_speed)
        empty = np.empty((0, self.space.dim))
        self.history = History(empty, empty, empty, np.empty((0, 3)))
        self._aims: list[Aim] = []  # every ray handed out, by its number
        self._seen = 0  # outcomes already in the posterior
        self._contacts = 0
        until_text = "" if until is None else f", until the surface std < {until * 1000:g} mm"
        self.origin = f"exploration of the region {region.text()} m for {touches} touches (seed {seed}{until_text})"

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
        std = open_std(surface, self.posterior, self.history)
        if self.until is not None and std < self.until:
            if std == 0:  # nothing left open to measure the std on: not the std's own stop
                return self._end(events, "no place on the predicted surface is left to touch")
            return self._end(events, f"the surface std is below {self.until * 1000:g} mm: {std * 1000:.2f} mm")
        for clear in (STRICT, RELAXED):
            aim, tries = self._first_reachable(surface, clear)
            if aim is not None:
                return self._choose(events, aim, (std, len(surface.std)), tries)
        return self._end(events, "no reachable candidate is left on the predicted surface")

    def _first_reachable(self, surface: Surface, clear: Clearances) -> tuple[Aim | None, int]:
        """The best aim that keeps `clear` and that the arm reaches (inverse kinematics for at most
        REACH_TRIES of them), and how many were tested."""
        found = surface_aims(surface, self.posterior, self.history, self.arm, self.speed, self.travel_height(), clear)
        probes = sorted(probe_aims(self.probes, self.posterior, self.history, clear), key=lambda a: -a.score)
        tries = 0
        for aim in heapq.merge(found, probes, key=lambda a: -a.score):  # both best first: rays built lazily
            if self.history.refused(self.space.to_model(aim.target)[0], aim.ray.direction):
                continue  # like a ray that proved out of reach: no IK needed to know
            if tries >= REACH_TRIES:
                break
            tries += 1
            if self._reachable(aim):
                if aim.phase == "probe":
                    self.probes = [ray for ray in self.probes if ray is not aim.ray]
                return aim, tries
            self.history.fail(self.space.to_model(aim.target)[0], aim.ray.direction)
        return None, tries

    def _reachable(self, aim: Aim) -> bool:
        """Inverse kinematics along the ray and above its start, where the travel comes down."""
        return self.reach.reaches(aim.ray, aim.target) and self.reach.reaches_from_above(aim.ray, self.travel_height())

    def _observe(self, outcome: RayOutcome) -> None:
        """One outcome into the posterior and the history."""
        history, space = self.history, self.space
        if outcome.kind is Outcome.UNREACHABLE:
            aim = self._aims[outcome.index]
            history.fail(space.to_model(aim.target)[0], aim.ray.direction)
            return
        start, end = outcome.free_segment()
        free = float((end - start) @ outcome.ray.direction)
        if outcome.kind is Outcome.CONTACT or not np.isnan(outcome.unconfirmed_at):
            free -= FREE_GAP  # the pad met something where the free segment ends: the surface is near
        if free > 0:
            self.posterior.add_free(start, outcome.ray.point(free))
        if outcome.kind is Outcome.CONTACT:
            self._contacts += 1
            if outcome.point is not None:  # a contact the detector had no channels for is counted, not used
                bend = np.arccos(np.clip(-outcome.ray.direction @ outcome.normal, -1.0, 1.0))
                on_rim = bend > self.arm.sensor.max_bend - RIM_MARGIN  # the spring bent all the way
                if on_rim:
                    normal = rim_normal(outcome.ray.direction, outcome.normal, self.arm.sensor.max_bend)
                    self.posterior.add_contact(outcome.point, normal, RIM_NORMAL_NOISE)
                else:
                    self.posterior.add_contact(outcome.point, outcome.normal)
                history.touched = np.vstack([history.touched, space.to_model(outcome.point)])
                if on_rim:
                    history.rims = np.vstack([history.rims.reshape(-1, space.dim), space.to_model(outcome.point)])
        history.crossed = self.posterior.free

    def _choose(self, events: EventSink, aim: Aim, surface: tuple[float, int] | None, tried: int) -> ApproachRay:
        """Record why this ray, and hand it out."""
        i = self._seen
        fields = {"ray": i, **aim.fields(), "tried": tried}
        text = f"ray {i}: {aim.phase} touch toward {np.round(aim.target, 3).tolist()} m"
        if surface is not None:  # the surface's largest std where it can be touched, and its points
            std, candidates = surface
            fields |= {"surface_std": std, "candidates": candidates}
            text += f", std {aim.std * 1000:.1f} mm there, surface std up to {std * 1000:.1f} mm"
        events("choice", text, **fields)
        self._aims.append(aim)
        self.history.touched = np.vstack([self.history.touched, self.space.to_model(aim.target)])
        return aim.ray

    def _end(self, events: EventSink, reason: str) -> None:
        events("explored", f"exploration done: {reason}", reason=reason, contacts=self._contacts, rays=self._seen)
        self.report(f"record: exploration done: {reason}")
        return None
