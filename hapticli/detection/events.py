"""The contact decision logic, once: a state machine over the two channels, sample by sample.

Channels (paper Sec. IV, Fig. 6): the magnitude of the gravity-compensated linear acceleration (an impact
spike at make) and the tilt of the sensor away from its neutral pose for the current arm pose (the pad
turning flat against the surface). The batch detector and the online StreamingDetector both feed this
machine, so `record`'s guarded moves stop on exactly the contacts that `detect` later reports.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import StrEnum

from hapticli.detection.thresholds import Thresholds


class EventKind(StrEnum):
    MAKE = "make"
    BREAK = "break"


@dataclass(frozen=True)
class ContactEvent:
    """A make or break. `t` is the instant it happened (make: start of the rising edge, break: first
    sample of the release); `t_decided` the sample at which the machine knew (t_decided - t = latency).
    `confirmed` (break only) says whether the contact was real: the tilt stayed above the break threshold
    for at least min_duration in total; unconfirmed contacts are chatter or impacts without contact."""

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

    Make: acceleration above accel_make or tilt above tilt_make (fires on that very sample). The make
    instant is moved back over the rising edge (samples still above the accel make or tilt break level,
    at most onset_window), because a fast tilt crosses the make level a sample or two after touching.
    Break: tilt below tilt_break for break_hold, and not before min_duration after make (debounce).
    """

    def __init__(self, thresholds: Thresholds) -> None:
        self.thresholds = thresholds
        self._history: deque[tuple[float, float, float]] = deque()
        self._in_contact = False
        self._t_make = 0.0
        self._tilted_time = 0.0
        self._below_since: float | None = None
        self._t_prev: float | None = None

    @property
    def in_contact(self) -> bool:
        return self._in_contact

    def update(self, t: float, accel: float, tilt: float) -> list[ContactEvent]:
        """Feed one sample (time s, |linear acceleration| m/s^2, tilt rad); return the events it causes."""
        th = self.thresholds
        dt = 0.0 if self._t_prev is None else max(t - self._t_prev, 0.0)
        self._t_prev = t
        self._history.append((t, accel, tilt))
        while self._history and self._history[0][0] < t - th.onset_window:
            self._history.popleft()
        if not self._in_contact:
            if accel > th.accel_make or tilt > th.tilt_make:
                self._in_contact = True
                self._t_make = self._onset()
                self._tilted_time = dt if tilt > th.tilt_break else 0.0
                self._below_since = None
                return [ContactEvent(EventKind.MAKE, self._t_make, t)]
            return []
        if tilt > th.tilt_break:
            self._tilted_time += dt
            self._below_since = None
        elif self._below_since is None:
            self._below_since = t
        if (
            self._below_since is not None
            and t - self._below_since >= th.break_hold
            and t - self._t_make >= th.min_duration
        ):
            return [self._break(self._below_since, t)]
        return []

    def finish(self) -> list[ContactEvent]:
        """End of the stream: close an open contact at the last sample."""
        if not self._in_contact or self._t_prev is None:
            return []
        t_end = self._below_since if self._below_since is not None else self._t_prev
        return [self._break(t_end, self._t_prev)]

    def _break(self, t_break: float, t_now: float) -> ContactEvent:
        self._in_contact = False
        self._history.clear()
        confirmed = self._tilted_time >= self.thresholds.min_duration
        return ContactEvent(EventKind.BREAK, t_break, t_now, confirmed)

    def _onset(self) -> float:
        """Earliest sample of the contiguous rising edge that ends at the newest sample."""
        th = self.thresholds
        onset = self._history[-1][0]
        for t, accel, tilt in reversed(self._history):
            if accel > th.accel_make or tilt > th.tilt_break:
                onset = t
            else:
                break
        return onset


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
