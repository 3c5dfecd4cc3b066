"""The contact decision logic, once: a state machine over the two channels, sample by sample.

Channels (paper Sec. IV, Fig. 6): the magnitude of the gravity-compensated linear acceleration (an impact
spike at make) and the tilt of the sensor away from its neutral pose for the current arm pose (the pad
turning flat against the surface). The batch detector and the online StreamingDetector both feed this
machine, so `record`'s guarded moves stop on exactly the contacts that `detect` later reports.

A contact is held while the pad is tilted, or, after an impact, while the arm rests: a pad that lands
flat on a surface met head-on (how guarded moves approach) shows no tilt at all, only the impact spike,
and stays pressed there until the arm moves again (the retract). Whether the arm moves comes from the
joint states (the same samples that give the neutral pose), not from the IMU.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum

from hapticli.detection.thresholds import Thresholds

# An impact stops the pad, not the arm: at the spike and on the next sample the arm still moves at its
# speed (a guarded move stops only after the make has fired). An arm whose joint speed is below this
# fraction of its peak over the last BRAKING_WINDOW seconds, or drops below it by the next sample, is
# braking: a spike then is (the residual of) its own deceleration, not an impact.
STEADY_FRACTION = 0.97
BRAKING_WINDOW = 0.05
# A contact made by an acceleration spike that has neither tilted nor rested when, this long after its make,
# the tilt rises through the make level, was a bump (or the arm's own jolt) ahead of a contact of its own:
# the real touch is where the tilt begins (a pad that touches tilts within a sample or two of its impact).
LATE_TILT = 0.05
# The tilt compares the IMU with forward kinematics of joint states stamped on another clock (TPDO arrival
# on the host, late by a loaded host's latency): a residual misalignment of TIMING_ALLOWANCE seconds is a
# fake tilt of the arm's angular speed times that. The machine decides on the tilt less that allowance
# (guarded approaches move at a fraction of a rad/s, transit moves at a few).
TIMING_ALLOWANCE = 0.015


class EventKind(StrEnum):
    MAKE = "make"
    BREAK = "break"


@dataclass(frozen=True)
class ContactEvent:
    """A make or break. `t` is the instant it happened (make: start of the rising edge, break: first
    sample of the release); `t_decided` the sample at which the machine knew (t_decided - t = latency).
    `confirmed` (break only) says whether the contact was real: held (tilted, or resting after an impact
    spike) for at least min_duration; unconfirmed ones are chatter, bumps, or sustained arm acceleration."""

    kind: EventKind
    t: float
    t_decided: float
    confirmed: bool = False


@dataclass(frozen=True)
class ContactInterval:
    """One contact from make to break, as the batch detector reports it."""

    t_make: float
    t_break: float
    confirmed: bool


class ContactStateMachine:
    """Free <-> contact with hysteresis, a break hold time and a minimum contact duration.

    Make: contact acceleration rising above accel_make (a sustained acceleration cannot make twice) or
    tilt above tilt_make; it fires on that very sample. The make instant is moved back over the rising
    edge of the triggering channel (samples still above the accel make or the tilt break level, at most
    onset_window), because a fast tilt crosses the make level a sample or two after touching, to halfway
    between the edge's first sample and the quiet one before.
    Held: tilt above tilt_break; or, when the make was an impact (a spike while the arm moved steadily,
    see STEADY_FRACTION), the arm at rest (or still within stop_window of the impact, stopping).
    Break: not held for break_hold, and not before min_duration after make (debounce). An acceleration
    make followed more than LATE_TILT later by a tilt above tilt_make, with no tilt or rest between, breaks
    (unconfirmed) where that tilt's edge begins and a new contact makes there.
    Confirmed: tilted for min_duration in total, or an impact (a spike shorter than spike_max) followed
    by min_duration at rest.
    """

    def __init__(self, thresholds: Thresholds) -> None:
        self.thresholds = thresholds
        self._history: deque[tuple[float, float, float, float]] = deque()  # (t, accel, tilt, joint speed)
        self._in_contact = False
        self._t_prev: float | None = None
        self._accel_prev = 0.0
        self._reset_contact(0.0)

    def _reset_contact(self, t_make: float) -> None:
        self._t_make = t_make
        self._impact = False  # made by an acceleration spike while the arm moved
        self._samples_since_make = 0
        self._spike_end: float | None = None  # first sample back below accel_make
        self._tilted_time = 0.0
        self._rest_time = 0.0
        self._was_tilted = False  # tilted above tilt_break at any sample of this contact
        self._released_since: float | None = None

    @property
    def in_contact(self) -> bool:
        return self._in_contact

    def update(self, t: float, accel: float, tilt: float, joint_speed: float) -> list[ContactEvent]:
        """Feed one sample: time (s), contact acceleration (m/s^2), tilt (rad) and the arm's joint speed
        (rad/s, the norm over the joints); return the events it causes."""
        th = self.thresholds
        t, accel, joint_speed = float(t), float(accel), float(joint_speed)
        tilt = max(float(tilt) - TIMING_ALLOWANCE * joint_speed, 0.0)
        moving = joint_speed > th.still_speed
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        self._history.append((t, accel, tilt, joint_speed))
        while self._history and self._history[0][0] < t - th.onset_window:
            self._history.popleft()
        rising = accel > th.accel_make >= self._accel_prev  # an acceleration make needs a rising edge
        self._accel_prev = accel
        if not self._in_contact:
            if rising or tilt > th.tilt_make:
                return [self._make(t, dt, accel, tilt, joint_speed, rising, moving)]
            return []
        if tilt > th.tilt_make and not self._was_tilted and self._rest_time == 0.0 and t - self._t_make > LATE_TILT:
            onset = max(self._onset(by_accel=False), self._t_make)
            history = list(self._history)
            ended = self._break(onset, t)
            self._history.extend(history)
            return [ended, self._make(t, dt, accel, tilt, joint_speed, False, moving)]
        held = self._hold(t, dt, accel, tilt, joint_speed)
        if held:
            self._released_since = None
        elif self._released_since is None:
            self._released_since = t
        if (
            self._released_since is not None
            and t - self._released_since >= th.break_hold
            and t - self._t_make >= th.min_duration
        ):
            return [self._break(self._released_since, t)]
        return []

    def _make(
        self, t: float, dt: float, accel: float, tilt: float, joint_speed: float, by_accel: bool, moving: bool
    ) -> ContactEvent:
        self._in_contact = True
        self._reset_contact(self._onset(by_accel=by_accel))
        recent = max(h[3] for h in self._history if h[0] >= t - BRAKING_WINDOW)
        self._impact = by_accel and moving and joint_speed >= STEADY_FRACTION * recent
        self._speed_at_make = joint_speed
        self._samples_since_make = 0
        self._hold(t, dt, accel, tilt, joint_speed)
        return ContactEvent(EventKind.MAKE, self._t_make, t)

    def _hold(self, t: float, dt: float, accel: float, tilt: float, joint_speed: float) -> bool:
        """Account one sample of an open contact; True if it holds the contact."""
        th = self.thresholds
        if self._samples_since_make == 1 and joint_speed < STEADY_FRACTION * self._speed_at_make:
            self._impact = False  # the arm slows down right at the spike: its own stop
        self._samples_since_make += 1
        if self._spike_end is None and accel <= th.accel_make:
            self._spike_end = t
        if self._impact and self._spike_end is None and t - self._t_make > th.spike_max:
            self._impact = False  # sustained acceleration: the arm's own motion, not an impact
        tilted = tilt > th.tilt_break
        self._was_tilted |= tilted
        resting = self._impact and joint_speed <= th.still_speed
        if tilted:
            self._tilted_time += dt
        if resting:
            self._rest_time += dt
        stopping = self._impact and t - self._t_make <= th.stop_window
        return tilted or resting or stopping

    def finish(self) -> list[ContactEvent]:
        """End of the stream: close an open contact at the last sample."""
        if not self._in_contact or self._t_prev is None:
            return []
        t_end = self._released_since if self._released_since is not None else self._t_prev
        return [self._break(t_end, self._t_prev)]

    def _break(self, t_break: float, t_now: float) -> ContactEvent:
        th = self.thresholds
        self._in_contact = False
        self._history.clear()
        spike = self._spike_end is not None and self._spike_end - self._t_make <= th.spike_max
        confirmed = self._tilted_time >= th.min_duration or (
            self._impact and spike and self._rest_time >= th.min_duration
        )
        return ContactEvent(EventKind.BREAK, t_break, t_now, confirmed)

    def _onset(self, by_accel: bool) -> float:
        """The make instant: between the last quiet sample before the rising edge of the channel that
        triggered (ending at the newest sample) and the edge's first sample (the midpoint halves the
        worst-case error of either end). Only the triggering channel counts: the other one's noise must
        not stretch the edge."""
        th = self.thresholds
        first = self._history[-1][0]
        quiet: float | None = None
        for t, accel, tilt, _ in reversed(self._history):
            if (accel > th.accel_make) if by_accel else (tilt > th.tilt_break):
                first = t
            else:
                quiet = t
                break
        return first if quiet is None else 0.5 * (quiet + first)


def intervals_from_events(events: list[ContactEvent]) -> list[ContactInterval]:
    """Pair makes with the breaks that follow them (the machine always alternates)."""
    out: list[ContactInterval] = []
    t_make: float | None = None
    for e in events:
        if e.kind is EventKind.MAKE:
            t_make = e.t
        elif t_make is not None:
            out.append(ContactInterval(t_make, e.t, e.confirmed))
            t_make = None
    return out
