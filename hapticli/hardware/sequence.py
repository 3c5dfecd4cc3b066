"""One rule for the sensor frames' u16 sequence numbers, live (the frame decoder) and offline (a session's
IMU messages): how many frames were lost, repeated or reordered, and how often the device restarted.

Each number is placed by its step from the newest number seen, taken as the nearest one modulo 2^16
(65535 -> 0 is one step):

- forward by k: the k - 1 numbers in between are lost (one of them may still come late, see below);
- 0, or back to a number seen within the last WINDOW: a duplicate (nothing lost, nothing new);
- back within WINDOW to a number not seen yet: a reordered frame, which was counted lost and is not;
- back by more than WINDOW, or forward by more than WINDOW onto one of the first WINDOW numbers (the
  sketch counts from 0 after a reset): the device restarted. Counting goes on from the new number;
  nothing is counted lost across a reset (how many frames the restart cost is unknown).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

MODULUS = 1 << 16  # the sequence number is a u16
WINDOW = 64  # frames: the latest a frame can come and still be a reorder, not a reset (0.64 s at 100 Hz)


@dataclass(frozen=True)
class SequenceCounts:
    received: int = 0  # frames counted (duplicates included)
    lost: int = 0  # numbers that never arrived
    duplicates: int = 0
    reordered: int = 0
    resets: int = 0  # device restarts

    def __str__(self) -> str:
        return (
            f"{self.lost} lost, {self.duplicates} duplicate, {self.reordered} reordered frames, "
            f"{self.resets} device reset{'' if self.resets == 1 else 's'}"
        )


class SequenceTracker:
    """Feed it sequence numbers in arrival (or time) order; `counts` says what they add up to."""

    def __init__(self) -> None:
        self._received = self._lost = self._duplicates = self._reordered = self._resets = 0
        self._newest: int | None = None  # the newest raw number
        self._index = 0  # the newest number's running index (unwrapped)
        self._seen: set[int] = set()  # running indices received within WINDOW of the newest

    def add(self, seq: int) -> None:
        self._received += 1
        if self._newest is None:
            self._restart(seq)
            return
        step = (seq - self._newest) % MODULUS
        if step >= MODULUS // 2:
            step -= MODULUS
        index = self._index + step
        if step < -WINDOW or (step > WINDOW and seq < WINDOW):
            self._resets += 1
            self._restart(seq)
        elif index in self._seen:
            self._duplicates += 1
        elif step < 0:
            self._reordered += 1
            self._lost -= 1
            self._seen.add(index)
        else:
            self._lost += step - 1
            self._newest, self._index = seq, index
            self._seen.add(index)
            if len(self._seen) > 2 * WINDOW:  # steps back beyond WINDOW are resets: older indices never count
                self._seen = {i for i in self._seen if i >= index - WINDOW}

    def _restart(self, seq: int) -> None:
        self._newest, self._index = seq, self._index + 2 * WINDOW  # far from every index seen before
        self._seen = {self._index}

    @property
    def counts(self) -> SequenceCounts:
        return SequenceCounts(self._received, self._lost, self._duplicates, self._reordered, self._resets)


def count_sequence(seq: Iterable[int]) -> SequenceCounts:
    """The counts of a whole run of sequence numbers (e.g. a session's IMU messages in time order)."""
    tracker = SequenceTracker()
    for s in seq:
        tracker.add(int(s))
    return tracker.counts
