"""The recorder's events: kind, a line of text, machine-readable fields (hapticli.session.events).

Every ray event has the field `ray` (its number in the session); the detector's channels at a decision are
`accel` (m/s^2) and `tilt` (rad); lengths are in metres, times in session seconds.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from hapticli.detection.streaming import ChannelSample
from hapticli.errors import OutputError
from hapticli.hardware.clock import Clock
from hapticli.session.writer import SessionWriter


def channels_text(sample: ChannelSample | None) -> str:
    """The detector's channels at a sample, for event texts."""
    return "" if sample is None else f" (|a| {sample.accel:.1f} m/s^2, tilt {np.degrees(sample.tilt):.1f} deg)"


def channels_fields(sample: ChannelSample | None) -> dict[str, float]:
    """The detector's channels at a sample, as event fields."""
    return {} if sample is None else {"accel": sample.accel, "tilt": sample.tilt}


class EventLog:
    """Writes events into the session, stamped with the session clock unless they say when."""

    def __init__(self, writer: SessionWriter, clock: Clock) -> None:
        self.writer = writer
        self.clock = clock

    def __call__(self, kind: str, text: str, t: float | None = None, **fields: Any) -> None:
        # a writer that failed (a full disk) raises again from every later write and from close(); here, on
        # the way to stopping the arm, it must not stand in the way
        with contextlib.suppress(OutputError):
            self.writer.write_event(self.clock.now() if t is None else t, kind, text, fields)
