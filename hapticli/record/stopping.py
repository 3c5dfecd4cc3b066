"""Ctrl-C and SIGTERM as a polite request: the recorder stops the arm, retracts and finishes the file.

A signal only sets a flag that the recorder's loops check, so it never lands in the middle of a CAN
transfer or a session write. A second signal makes the stop urgent (no retract).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class StopRequest:
    """Set by signal handlers (or by anyone), polled by the recorder."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.count = 0
        self.reason = ""

    def request(self, reason: str) -> None:
        self.count += 1
        self.reason = self.reason or reason
        self._event.set()

    @property
    def requested(self) -> bool:
        return self._event.is_set()

    @property
    def urgent(self) -> bool:
        """A second request: stop at once, do not retract."""
        return self.count >= 2


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest) -> Iterator[StopRequest]:
    """Within the block, SIGINT and SIGTERM request a stop instead of killing the process (main thread)."""

    def handler(signum: int, _frame: FrameType | None) -> None:
        stop.request(signal.Signals(signum).name)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
