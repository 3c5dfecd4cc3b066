"""The ray loop: one ray is travel to its start, guarded approach, dwell, retract, and its outcome.

Per ray the travel to its start (straight pad legs via the safe height, hapticli.record.travel) and inverse
kinematics along the whole ray are solved first (an unreachable ray is skipped and logged, not a crash, and
the arm does not move), then the travel, a short still pause in free air, then the guarded approach (events
'approach' at its start and 'retracted' at its end bracket the time the pad may touch): on a make the arm
halts, dwells until the sensor has settled, and the contact counts if the pad stayed tilted the way the
detector confirms contacts (otherwise the approach goes on: an impact without contact); then it retracts
along the ray. Reaching the ray's maximum travel without contact is a miss.

RayRunner.run_ray is all a planner needs: a fixed Plan hands its rays in order (Recorder.run), an
exploring planner chooses each next ray from the outcomes so far (RaySource.next_ray), and writes why into
the session through the event sink it is handed with them. A contact's outcome carries the point and
normal the tool estimates from it (kinematics.spring.contact_estimate, as `detect` does: the fingertip at
the make, the spring bent as the sensor's settled orientation says), so a planner needs no other channel.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.detection.streaming import ChannelSample
from hapticli.errors import HardwareError
from hapticli.kinematics.chain import Unreachable, forward
from hapticli.kinematics.spring import contact_estimate, pad_pose
from hapticli.record.events import channels_fields, channels_text
from hapticli.record.motion import Motion, Stopped
from hapticli.record.path import MAX_JOINT_STEP, JointPath, RayPath, solve_ray
from hapticli.record.plan import ApproachRay
from hapticli.record.settings import RecordSettings
from hapticli.record.streams import RecordingStreams
from hapticli.record.travel import plan_travel

MAX_UNCONFIRMED = 3  # makes without tilt (impacts, the arm's own jerks) after which a ray is given up


class Outcome(StrEnum):
    CONTACT = "contact"
    MISS = "miss"
    UNREACHABLE = "unreachable"


@dataclass(frozen=True)
class RayOutcome:
    """What one ray found. `travelled`, `pad_rotation` and `pad_position` say where the unbent pad was when
    the approach ended (a contact: after the dwell, pressed onto the surface; a miss: at the end of the
    reachable travel), in the base frame."""

    kind: Outcome
    ray: ApproachRay
    index: int  # the ray's number in the session (the 'ray i' of its events)
    travelled: float = 0.0  # m along the ray from its start
    pad_rotation: np.ndarray | None = None  # (3, 3)
    pad_position: np.ndarray | None = None  # (3,) m
    make_time: float = math.nan  # a contact: the detector's make time (s, session clock)
    make_sample: ChannelSample | None = None  # a contact: the detector's channels that decided the make
    reason: str = ""  # unreachable: why
    point: np.ndarray | None = None  # a contact: (3,) m, the contact point the tool estimates
    normal: np.ndarray | None = None  # a contact: (3,) unit, the outward surface normal it estimates
    unconfirmed_at: float = math.nan  # m along the ray of its first make the pad did not confirm (nan: none)

    def fields(self) -> dict[str, Any]:
        """The outcome as event fields (hapticli.record.events)."""
        fields: dict[str, Any] = {"ray": self.index, "outcome": str(self.kind)}
        if self.kind is Outcome.UNREACHABLE:
            return {**fields, "reason": self.reason}
        fields |= {"travelled": self.travelled, "pad_position": self.pad_position, "pad_rotation": self.pad_rotation}
        if math.isfinite(self.make_time):
            fields |= {"t_make": self.make_time, **channels_fields(self.make_sample)}
        if self.point is not None:
            fields |= {"point": self.point, "normal": self.normal}
        return fields

    def free_segment(self) -> tuple[np.ndarray, np.ndarray]:
        """(start, end), each (3,): the part of the ray the pad crossed in free air (up to where it stopped,
        or to its first unconfirmed make: something was there, and the pad went on into it; nothing for an
        unreachable ray)."""
        free = self.travelled if math.isnan(self.unconfirmed_at) else min(self.travelled, self.unconfirmed_at)
        return self.ray.start, self.ray.point(free)


EventSink = Callable[..., None]  # (kind, text, t=None, **fields): writes an event into the session


class RaySource(Protocol):
    """Where the recorder's rays come from: a fixed Plan, or a planner that looks at the outcomes so far."""

    origin: str  # for the 'start' event and the metadata: a file name or how the rays are chosen

    @property
    def planned(self) -> int:
        """How many rays at most."""

    def travel_height(self) -> float:
        """The height (m) over the table of the travel between rays."""

    def next_ray(self, outcomes: Sequence[RayOutcome], events: EventSink) -> ApproachRay | None:
        """The next ray given every outcome so far, or None: done; `events` records the source's own
        decisions (why this ray, why it stops) in the session."""


class RayRunner:
    """Runs rays one at a time on a recording (the plan thread's state: the ray the pad is on)."""

    def __init__(
        self,
        arm: ArmConfig,
        motion: Motion,
        streams: RecordingStreams,
        settings: RecordSettings,
        travel_height: float,
    ) -> None:
        self.arm, self.motion, self.streams, self.settings = arm, motion, streams, settings
        self.travel_height = travel_height
        self.count = 0  # rays run so far
        self.events = streams.events
        self._on_ray: tuple[int, RayPath] | None = None  # the ray the pad is on (a stop retracts along it)

    def run_ray(self, ray: ApproachRay) -> RayOutcome:
        """Travel to the ray's start, approach, dwell on a contact, retract: what it found."""
        i = self.count
        self.count += 1
        try:  # everything solved before the arm moves: a ray that cannot be reached safely is not tried
            legs, path = self._solve(ray)
        except Unreachable as exc:
            outcome = RayOutcome(Outcome.UNREACHABLE, ray, i, reason=str(exc))
            self.events("unreachable", f"ray {i}: {exc}", **outcome.fields())
            return outcome
        if not path.complete:
            text = f"ray {i}: reachable for {path.length * 1000:.0f} of {ray.max_travel * 1000:.0f} mm only"
            self.events("unreachable", text, ray=i, reachable=path.length, max_travel=ray.max_travel)
        for leg in legs:
            self.motion.stream(leg, 0, len(leg.s) - 1, self.settings.travel_speed_pad, guarded=False)
        self.motion.travel(path.q[0])  # the same pose to within IK tolerance: only closes the residual
        self._on_ray = (i, path)
        text = f"ray {i}: at its start {np.round(ray.start, 4).tolist()} m"
        fields = {"start": ray.start, "direction": ray.direction, "max_travel": ray.max_travel, "speed": ray.speed}
        self.events("approach", text, ray=i, **fields)
        self.motion.pause(self.settings.free_air_pause)
        self._wait_free(i)
        outcome = self._approach(i, ray, path)
        if outcome.kind is Outcome.MISS:
            text = f"ray {i}: no contact within {path.length * 1000:.0f} mm of travel"
            self.events("miss", text, **outcome.fields(), reachable=path.length)
        self.retract()
        return outcome

    def retract(self) -> None:
        """Back along the ray the pad is on to its start (nothing when it is on none)."""
        if self._on_ray is None:
            return
        i, path = self._on_ray
        self.motion.retract(path, self.settings.retract_speed)
        self._on_ray = None
        self.events("retracted", "back at the ray's start", ray=i)

    def safe_stop(self) -> None:
        """After a stop request: halt, then retract along the ray unless the request was urgent."""
        with contextlib.suppress(HardwareError):
            self.motion.halt()
            if not self.motion.stop.urgent and self._on_ray is not None:
                self.events("stopped", "retracting along the ray", ray=self._on_ray[0])
                try:
                    self.retract()
                except Stopped:
                    self.motion.halt()

    def _solve(self, ray: ApproachRay) -> tuple[list[JointPath], RayPath]:
        """The travel legs to the ray's start and the joint path along it; Unreachable if either fails."""
        q_now = self.motion.position()
        R, p = forward(self.arm, q_now)
        pad = pad_pose(self.arm.sensor, R, p)[1]
        legs = plan_travel(self.arm, q_now, pad, R[:, 2], ray, self.travel_height)
        q_start = legs[-1].q[-1] if legs else q_now
        path = solve_ray(self.arm, ray, q_start)
        if np.max(np.abs(path.q[0] - q_start)) > MAX_JOINT_STEP:
            raise Unreachable("the ray's start is reached in another IK branch than the travel's end")
        return legs, path

    def _wait_free(self, i: int) -> None:
        """Before a guarded move the detector must be out of contact (a make during travel has ended)."""
        detector, clock = self.streams.detector, self.motion.clock
        deadline = clock.now() + self.settings.free_wait
        self.motion.poll_until(lambda: not detector.in_contact or clock.now() >= deadline)
        if detector.in_contact:
            last = detector.last
            text = f"ray {i}: detector still in contact at the ray's start{channels_text(last)}"
            self.events("warning", text, ray=i, **channels_fields(last))

    def _approach(self, i: int, ray: ApproachRay, path: RayPath) -> RayOutcome:
        """Guarded moves along the ray until a confirmed contact or its end (a miss)."""
        motion, guard = self.motion, self.streams.guard
        index, unconfirmed_at = 0, math.nan
        for _ in range(MAX_UNCONFIRMED + 1):
            index = motion.stream(path, index, len(path.s) - 1, ray.speed, guarded=True)
            if not guard.touched:
                break
            t_make, channels = guard.make_time, guard.make_sample
            confirmed = motion.dwell()
            R_pad, pad, travelled = self._pad(ray)
            if confirmed:
                point, normal = self._surface(channels)
                outcome = RayOutcome(
                    Outcome.CONTACT,
                    ray,
                    i,
                    travelled,
                    R_pad,
                    pad,
                    t_make,
                    channels,
                    point=point,
                    normal=normal,
                    unconfirmed_at=unconfirmed_at,
                )
                text = (
                    f"ray {i}: contact made{channels_text(channels)} after {travelled * 1000:.1f} mm; "
                    f"pad (unbent) at {np.round(pad, 4).tolist()} m"
                )
                self.events("contact", text, t_make, **outcome.fields())
                return outcome
            # the detector's own test of a real contact (a confirmed break): the pad stays tilted
            text = f"ray {i}: make{channels_text(channels)} after {travelled * 1000:.1f} mm without the pad tilting"
            made = {"t_make": t_make, "travelled": travelled, **channels_fields(channels)}
            self.events("unconfirmed", text + "; going on", t_make, ray=i, **made)
            if math.isnan(unconfirmed_at):
                unconfirmed_at = travelled
            index = int(np.argmin(np.linalg.norm(path.q - motion.position(), axis=1)))
        R_pad, pad, travelled = self._pad(ray)
        return RayOutcome(Outcome.MISS, ray, i, travelled, R_pad, pad, unconfirmed_at=unconfirmed_at)

    def _surface(self, make: ChannelSample | None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The contact point and normal from the fingertip at the make and the settled sensor now."""
        settled = self.streams.latest
        if make is None or settled is None:
            return None, None
        point, normal, _ = contact_estimate(self.arm.sensor, make.R_tip, make.p_tip, settled.R_sensor)
        return point, normal

    def _pad(self, ray: ApproachRay) -> tuple[np.ndarray, np.ndarray, float]:
        """The unbent pad's rotation (3, 3) and centre (3,) where the arm is, and how far along the ray."""
        R, p = forward(self.arm, self.motion.position())
        R_pad, pad = pad_pose(self.arm.sensor, R, p)
        return R_pad, pad, float((pad - ray.start) @ ray.direction)
