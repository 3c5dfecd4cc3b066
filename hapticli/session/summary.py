"""summarize: what `hapticli info` shows of a recording, read without decoding a single message."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hapticli.hardware.sequence import count_sequence
from hapticli.session import schema
from hapticli.session.recording import open_recording


@dataclass
class TopicSummary:
    topic: str
    msgtype: str
    count: int
    first: float  # s, log time of the first message
    last: float

    @property
    def rate(self) -> float:
        """Mean message rate (Hz) between the first and the last message."""
        span = self.last - self.first
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class SessionSummary:
    path: str
    profile: str
    library: str
    topics: list[TopicSummary]
    imu_frames: int
    lost_frames: int | None  # by the sequence numbers, the recorder's live rule; None: the recording has none
    duplicate_frames: int | None
    reordered_frames: int | None
    device_resets: int | None
    metadata: dict[str, dict[str, str]]
    attachments: list[dict[str, Any]] = field(default_factory=list)  # name, media_type, bytes

    @property
    def start(self) -> float:
        return min((t.first for t in self.topics), default=0.0)

    @property
    def end(self) -> float:
        return max((t.last for t in self.topics), default=0.0)

    @property
    def duration(self) -> float:
        return self.end - self.start

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for t, row in zip(self.topics, d["topics"], strict=True):
            row["rate"] = t.rate
        d.update(start=self.start, end=self.end, duration=self.duration)
        return d


def summarize(path: str | os.PathLike[str]) -> SessionSummary:
    """Topics, times, metadata and attachments of any recording open_recording reads; lost frames from
    hapticli's own frame sequence numbers (None for other recordings, which have none)."""
    p = Path(path)
    with open_recording(p) as rec:
        times: dict[str, list[int]] = {}
        imu_seq: list[tuple[int, int]] = []  # (log time, frame sequence number)
        for topic, log_time, sequence in rec.log_times():
            first_last = times.setdefault(topic, [log_time, log_time, 0])
            first_last[0] = min(first_last[0], log_time)
            first_last[1] = max(first_last[1], log_time)
            first_last[2] += 1
            if topic == schema.IMU.name:
                imu_seq.append((log_time, sequence))
        metadata = rec.metadata()
        attachments = [{"name": n, "media_type": m, "bytes": len(d)} for n, m, d in rec.attachments()]
        types = {t: info.msgtype for t, info in rec.topics.items()}
        profile, library, own = rec.profile, rec.library, rec.own
    frames = count_sequence(q for _, q in sorted(imu_seq)) if own else None
    topics = [
        TopicSummary(topic, types.get(topic, ""), n, schema.to_seconds(first), schema.to_seconds(last))
        for topic, (first, last, n) in sorted(times.items())
    ]
    return SessionSummary(
        path=str(p),
        profile=profile,
        library=library,
        topics=topics,
        imu_frames=len(imu_seq),
        lost_frames=frames.lost if frames else None,
        duplicate_frames=frames.duplicates if frames else None,
        reordered_frames=frames.reordered if frames else None,
        device_resets=frames.resets if frames else None,
        metadata=metadata,
        attachments=attachments,
    )
