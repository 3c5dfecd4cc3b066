"""The lock-step bench's clock and sensor link: simulated time passes only while the host waits for it.

On the real-time bench (sim/bench.py, lockstep = false) the drives and the Arduino are threads pacing a
ScaledClock, so a session can run only as fast as two cores keep all of them on time, and the host's
thread scheduling shows in the data. Here the devices are periodic tasks of a LockstepClock instead: the
recorder's plan thread sleeps on the clock, its stream thread waits in LockstepSensorLink.read, and the
clock moves from one device instant to the next only when the plan thread is asleep and the stream
thread has handled every sample so far. The host is thus infinitely fast in simulated time, a session
runs as fast as the CPU computes it, and the same seed gives the same session sample for sample.

Protocol (one plan thread and one stream thread, as the recorder has):
- `sleep(s)` registers a wake-up time and blocks. Without a live stream thread (a single-threaded user,
  or the recorder's stream thread has ended) the sleeping thread runs the tasks up to its wake-up itself.
- `wait_for(ready, timeout)` (the stream thread) runs the next instant's tasks while a sleeper is not yet
  due, wakes the due sleepers once everything before them has been handled, and otherwise waits up to
  `timeout` wall seconds for someone to sleep (the host is computing: simulated time stands still).
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from hapticli.errors import HardwareError
from hapticli.hardware.clock import Clock
from hapticli.hardware.sensor import FrameStream, SensorLink, SensorStats
from hapticli.samples import ImuSample
from hapticli.sim.emulated_arduino import ArduinoSketch

_READER_GRACE_S = 0.5  # wall seconds a first sleep waits for a stream thread to show up before running alone
_POLL_S = 0.05  # wall seconds between a sleeper's checks that the stream thread is still alive
_QUEUE_FRAMES = 4096  # samples buffered for a reader that is not reading (a serial port's buffer, roughly)


@dataclass(order=True)
class _Task:
    due: int  # ns since the clock's start
    order: int
    period: int = field(compare=False)
    first: int = field(compare=False)
    count: int = field(compare=False)
    run: Callable[[float], None] = field(compare=False)


def _ns(seconds: float) -> int:
    return round(seconds * 1e9)


class LockstepClock(Clock):
    """Session time driven by its own periodic tasks (the simulated devices) and the host's waits.

    Time is kept in integer nanoseconds since `start`: a frame due at 3.01 s and a sleeper waking at
    3.00 s + 10 ms must be the same instant, which floats near a Unix date (resolution 0.2 us) cannot tell
    apart reliably."""

    def __init__(self, start: float = 0.0) -> None:
        self.start = float(start)
        self._t = 0  # ns since start
        self._cv = threading.Condition()
        self._tasks: list[_Task] = []
        self._order = itertools.count()
        self._sleepers: dict[threading.Thread, int] = {}
        self._reader: threading.Thread | None = None
        self._alone = False  # no stream thread came within the grace period: sleepers run the tasks

    def now(self) -> float:
        return self.start + self._t * 1e-9

    def every(self, period: float, run: Callable[[float], None], first: float | None = None) -> None:
        """Call run(t) at t = first, first + period, ... (session times; default first: now)."""
        if not _ns(period) > 0:
            raise ValueError(f"task period must be positive, got {period}")
        t0 = self._t if first is None else _ns(first - self.start)
        with self._cv:
            heapq.heappush(self._tasks, _Task(t0, next(self._order), _ns(period), t0, 0, run))

    # -- the plan thread -------------------------------------------------------------------------------
    def sleep(self, seconds: float) -> None:
        if not seconds > 0:
            return
        me = threading.current_thread()
        with self._cv:
            until = self._t + max(_ns(seconds), 1)  # a positive wait always moves time: loops "until t_end" end
            if self._reader is None and not self._alone:
                self._cv.wait_for(lambda: self._reader is not None, _READER_GRACE_S)
                self._alone = self._reader is None
            self._sleepers[me] = until
            self._cv.notify_all()
            while me in self._sleepers:
                reader = self._reader
                if reader is None or reader is me or not reader.is_alive():
                    self._run_until(until)
                    del self._sleepers[me]
                    break
                self._cv.wait(_POLL_S)

    # -- the stream thread -----------------------------------------------------------------------------
    def wait_for(self, ready: Callable[[], bool], timeout: float) -> bool:
        """Let simulated time pass for sleeping threads until ready() (True) or `timeout` wall seconds
        with nobody asleep (False)."""
        with self._cv:
            if self._reader is not threading.current_thread():
                self._reader = threading.current_thread()
                self._cv.notify_all()
            deadline = time.monotonic() + timeout
            while not ready():
                if self._sleepers:
                    due = [th for th, until in self._sleepers.items() if until <= self._t]
                    if due:  # everything up to their wake-up has been handled: let them run
                        for th in due:
                            del self._sleepers[th]
                        self._cv.notify_all()
                    else:
                        self._run_next(min(self._sleepers.values()))
                    continue
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cv.wait(remaining)
            return True

    # -- tasks -----------------------------------------------------------------------------------------
    def _run_next(self, limit: int) -> None:
        """Move to the next instant with tasks (at most `limit` ns) and run all of them there."""
        if not self._tasks or self._tasks[0].due > limit:
            self._t = max(self._t, limit)
            return
        t = self._tasks[0].due
        self._t = max(self._t, t)
        while self._tasks and self._tasks[0].due <= t:
            task = heapq.heappop(self._tasks)
            task.run(self.start + task.due * 1e-9)
            task.count += 1
            task.due = task.first + task.count * task.period
            heapq.heappush(self._tasks, task)

    def _run_until(self, until: int) -> None:
        while self._t < until:
            self._run_next(until)


class LockstepSensorLink(SensorLink):
    """The Arduino sketch's frames handed straight to the host's decoder at their own simulated time."""

    def __init__(self, sketch: ArduinoSketch, clock: LockstepClock, name: str = "lockstep") -> None:
        self.port_url = name
        self.sketch = sketch
        self.clock = clock
        self._stream = FrameStream()
        self._queue: deque[ImuSample] = deque(maxlen=_QUEUE_FRAMES)
        self._unplugged = False
        clock.every(sketch.period, self._send)

    def _send(self, t: float) -> None:
        if not self._unplugged:
            self._queue.extend(self._stream.feed(self.sketch.frame_bytes(t), t))

    def read(self, timeout: float) -> list[ImuSample]:
        if self._unplugged:
            raise HardwareError(f"sensor port {self.port_url}: connection lost (cable unplugged)")
        if timeout > 0 and not self._queue:
            self.clock.wait_for(lambda: bool(self._queue) or self._unplugged, timeout)
        samples = []
        while self._queue:
            samples.append(self._queue.popleft())
        return samples

    def unplug(self) -> None:
        """Pull the cable: the next read fails as with a pulled USB cable."""
        self._unplugged = True

    @property
    def stats(self) -> SensorStats:
        return self._stream.stats

    def close(self) -> None:
        self._unplugged = True
