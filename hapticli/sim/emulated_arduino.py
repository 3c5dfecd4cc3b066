"""An emulated Arduino Due: the sketch's frames written into a pseudo-terminal at 100 Hz on the Clock.

The reader opens `.port` exactly like /dev/ttyACM0, so the serial code path under test is the real one.
Faults for tests: garbage bytes on the line, frames with a corrupted CRC, dropped frames, and an unplugged
cable (the pty master is closed, so the reader's next read fails as with a pulled USB cable).
"""

from __future__ import annotations

import contextlib
import os
import threading
import tty
from collections.abc import Callable

from hapticli.hardware.bno055_frame import DELIMITER, RawRegisters, cobs_decode, cobs_encode, encode_frame
from hapticli.hardware.clock import Clock

MAX_LATE_FRAMES = 10  # frames (0.1 s at 100 Hz) the emulator may run late before it skips


class ArduinoSketch:
    """The sketch's side of the line: sequence numbers, the device's microsecond clock, the frame bytes for
    session time t from `source(t)`, and injected faults. EmulatedArduino puts them into a pty on its own
    thread; the lock-step bench (sim/lockstep.py) hands them to the host's decoder directly."""

    def __init__(self, source: Callable[[float], RawRegisters], clock: Clock, rate_hz: float = 100.0) -> None:
        self.source = source
        self.clock = clock
        self.period = 1.0 / rate_hz
        self.sent = 0  # frames put on the line (not counting deliberately dropped ones)
        self._seq = 0
        self._lock = threading.Lock()
        self._garbage = b""
        self._corrupt = 0
        self._drop = 0
        self._t0 = clock.now()

    def inject_garbage(self, data: bytes) -> None:
        """Write `data` onto the line before the next frame."""
        with self._lock:
            self._garbage += data

    def corrupt_next(self, n: int = 1) -> None:
        """Flip a bit in the next n frames after their CRC was computed."""
        with self._lock:
            self._corrupt += n

    def drop_next(self, n: int = 1) -> None:
        """Skip sending the next n frames (their sequence numbers are used up, as on a lossy link)."""
        with self._lock:
            self._drop += n

    def frame_bytes(self, t: float) -> bytes:
        """One frame for session time t, honouring injected faults (advances the sequence number)."""
        device_us = round((t - self._t0) * 1e6)
        wire = encode_frame(self._seq, device_us, self.source(t))
        self._seq = (self._seq + 1) & 0xFFFF
        with self._lock:
            prefix, self._garbage = self._garbage, b""
            if self._drop:
                self._drop -= 1
                return prefix
            if self._corrupt:
                self._corrupt -= 1
                raw = bytearray(cobs_decode(wire[:-1]))
                raw[6] ^= 0x01  # one bit of the quaternion: framing intact, CRC wrong
                wire = cobs_encode(bytes(raw)) + DELIMITER
        self.sent += 1
        return prefix + wire


class EmulatedArduino(ArduinoSketch):
    """Writes the sketch's COBS frames into a pty; start() launches the 100 Hz thread."""

    def __init__(self, source: Callable[[float], RawRegisters], clock: Clock, rate_hz: float = 100.0) -> None:
        super().__init__(source, clock, rate_hz)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes pass untouched until (and after) the reader sets its own mode
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self.overruns = 0  # frames the pty could not take (nobody reading)
        self.skipped = 0  # frames skipped because the thread ran late (see _run)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> EmulatedArduino:
        self._thread = threading.Thread(target=self._run, name="emulated-arduino", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        """Send a frame every period. A real board makes its frames in real time; only their delivery is
        late. Starved of the interpreter, this thread would instead send a backlog stamped seconds in the
        past, which the host's clock fit reads as latency: frames more than MAX_LATE_FRAMES overdue are
        skipped, their sequence numbers used up, so the host counts them as lost."""
        next_t = self.clock.now()
        while not self._stop.is_set():
            late = int((self.clock.now() - next_t) / self.period)
            if late > MAX_LATE_FRAMES:
                self._seq = (self._seq + late) & 0xFFFF
                self.skipped += late
                next_t += late * self.period
            data = self.frame_bytes(next_t)
            try:
                os.write(self._master, data)
            except BlockingIOError:
                self.overruns += 1
            except OSError:
                return  # unplugged
            next_t += self.period
            self.clock.sleep(next_t - self.clock.now())

    def unplug(self) -> None:
        """Pull the cable: stop sending and close the pty, so the reader's reads fail."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._master = self._slave = -1

    def close(self) -> None:
        if self._master >= 0:
            self.unplug()
