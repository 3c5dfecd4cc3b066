"""BagRecording: ROS 1 .bag files and ROS 2 bags (a rosbag2 directory, or its .db3 / .mcap storage file)
through rosbags' AnyReader, which reads the message definitions stored in the bag (ROS 2 Humble's when
an old sqlite3 bag has none).

CDR messages of the per-sample types (IMU, joint states, vectors) go through session/cdr.py's
fixed-layout readers, as in hapticli's own MCAP files; everything else through rosbags' deserialisers.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from rosbags.highlevel import AnyReader

from hapticli.errors import InputError
from hapticli.session import cdr, schema
from hapticli.session.columns import Columns
from hapticli.session.recording import Message, TopicInfo


def _unreadable(path: Path, exc: BaseException) -> InputError:
    return InputError(f"{path}: not a readable ROS bag ({type(exc).__name__}: {exc})")


class BagRecording:
    """A ROS 1 or ROS 2 bag opened for reading (see session/recording.py's Recording)."""

    own = False  # a bag never carries hapticli's metadata: its frame counters and arm are not in it

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            raise InputError(f"cannot read {path}: no such file or directory")
        try:
            self._reader = AnyReader([path], default_typestore=schema.typestore())
            self._reader.open()
        except FileNotFoundError as exc:
            raise InputError(f"{path}: not a ROS bag ({exc})") from None
        except Exception as exc:  # apsw's sqlite errors and the decompressors' have no common base
            raise _unreadable(path, exc) from None
        self.ros1 = not self._reader.is2
        self.profile = "ros1" if self.ros1 else "ros2"
        self.library = "rosbag1" if self.ros1 else "rosbag2"
        self.topics: dict[str, TopicInfo] = {}
        for c in self._reader.connections:
            n = c.msgcount + (self.topics[c.topic].count if c.topic in self.topics else 0)
            self.topics[c.topic] = TopicInfo(c.msgtype, n)

    def _decode(self, raw: bytes, msgtype: str):
        fixed = None if self.ros1 else cdr.READERS.get(msgtype)
        if fixed is not None and raw[:4] == cdr.ENCAPSULATION:
            return fixed(raw)
        return self._reader.deserialize(raw, msgtype)

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        wanted = set(topics)
        connections = [c for c in self._reader.connections if c.topic in wanted]
        if not connections:
            return
        try:
            for conn, timestamp, raw in self._reader.messages(connections=connections):
                yield Message(conn.topic, self._decode(raw, conn.msgtype), 0, timestamp)
        except Exception as exc:  # as in __init__: a damaged bag raises from sqlite, bz2, lz4 or the parser
            raise _unreadable(self.path, exc) from None

    def messages_and_columns(
        self, topics: Iterable[str], columnar: Iterable[str]
    ) -> tuple[list[Message], dict[str, Columns]]:
        return list(self.messages(topics)), {}  # a bag's messages are decoded one by one

    def log_times(self) -> Iterator[tuple[str, int, int]]:
        try:
            for conn, timestamp, _ in self._reader.messages():
                yield conn.topic, timestamp, 0
        except Exception as exc:
            raise _unreadable(self.path, exc) from None

    def metadata(self) -> dict[str, dict[str, str]]:
        return {}

    def attachments(self) -> list[tuple[str, str, bytes]]:
        return []

    def __enter__(self) -> BagRecording:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._reader.close()
