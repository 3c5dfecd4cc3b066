"""The one clock that every device thread and the recorder share.

Emulated drives and the emulated Arduino pace themselves with `sleep` and stamp data with `now`, so a
ScaledClock makes a whole simulated session run faster than real time without changing any timing logic.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod


class Clock(ABC):
    """Session time in float seconds."""

    @abstractmethod
    def now(self) -> float:
        """Current session time (s)."""

    @abstractmethod
    def sleep(self, seconds: float) -> None:
        """Let `seconds` of session time pass (non-positive: return at once)."""


class WallClock(Clock):
    """Real time: Unix time, so that session stamps are absolute dates."""

    def now(self) -> float:
        return time.time()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class ScaledClock(Clock):
    """Simulated time running `rate` times faster than wall time (monotonic, starts at `start`)."""

    def __init__(self, rate: float, start: float | None = None) -> None:
        if not rate > 0:
            raise ValueError(f"clock rate must be positive, got {rate}")
        self.rate = float(rate)
        self._start = time.time() if start is None else float(start)
        self._wall0 = time.monotonic()

    def now(self) -> float:
        return self._start + (time.monotonic() - self._wall0) * self.rate

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds / self.rate)
