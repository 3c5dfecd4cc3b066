"""summarize: what `hapticli info` shows of a session, read without decoding a single message."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hapticli.hardware.sequence import count_sequence
from hapticli.session import schema
from hapticli.session.reader import UNREADABLE, corrupt, open_session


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
    lost_frames: int  # by the sequence numbers, the same rule as the recorder's live count
    duplicate_frames: int
    reordered_frames: int
    device_resets: int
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
    p = Path(path)
    f, reader = open_session(p)
    with f:
        try:
            header = reader.get_header()
            times: dict[str, list[int]] = {}
            types: dict[str, str] = {}
            imu_seq: list[tuple[int, int]] = []  # (log time, frame sequence number)
            for sch, channel, message in reader.iter_messages(log_time_order=False):
                first_last = times.setdefault(channel.topic, [message.log_time, message.log_time, 0])
                first_last[0] = min(first_last[0], message.log_time)
                first_last[1] = max(first_last[1], message.log_time)
                first_last[2] += 1
                types[channel.topic] = sch.name if sch else ""
                if channel.topic == schema.IMU.name:
                    imu_seq.append((message.log_time, message.sequence))
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = [
                {"name": a.name, "media_type": a.media_type, "bytes": len(a.data)} for a in reader.iter_attachments()
            ]
        except UNREADABLE as exc:
            raise corrupt(p, "cannot read messages", exc) from None
    frames = count_sequence(q for _, q in sorted(imu_seq))
    topics = [
        TopicSummary(topic, types[topic], n, first / 1e9, last / 1e9)
        for topic, (first, last, n) in sorted(times.items())
    ]
    return SessionSummary(
        path=str(p),
        profile=header.profile,
        library=header.library,
        topics=topics,
        imu_frames=len(imu_seq),
        lost_frames=frames.lost,
        duplicate_frames=frames.duplicates,
        reordered_frames=frames.reordered,
        device_resets=frames.resets,
        metadata=metadata,
        attachments=attachments,
    )
