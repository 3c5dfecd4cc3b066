"""open_recording: one interface over every recording hapticli reads.

- MCAP files of any writer (hapticli, rosbag2's MCAP storage, Foxglove, ...) through the mcap library,
  with every CRC the file carries checked (session/integrity.py), hapticli's own message definitions
  decoded by fixed-layout readers (session/cdr.py) and any other ROS 2 definition by mcap_ros2;
- ROS 2 bags (a rosbag2 directory, or one of its .db3/.mcap storage files) and ROS 1 .bag files through
  rosbags' AnyReader (session/bag.py).

Message types are named the ROS 2 way (sensor_msgs/msg/Imu) whatever the source; decoded messages are
attribute views with the ROS 2 field names.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from hapticli.errors import InputError

if TYPE_CHECKING:
    from hapticli.session.columns import Columns

MCAP_MAGIC = b"\x89MCAP0\r\n"
BAG_SUFFIXES = (".bag", ".db3")  # and directories (rosbag2)


@dataclass(frozen=True)
class TopicInfo:
    msgtype: str  # ROS 2 name, e.g. sensor_msgs/msg/Imu
    count: int


class Message(NamedTuple):
    """One message of a recording (a tuple: a session has hundreds of thousands, and a frozen dataclass
    costs several times a tuple to create)."""

    topic: str
    msg: Any  # decoded, attribute access with the ROS 2 field names
    sequence: int  # MCAP's sequence field (hapticli: the BNO055 frame counter); 0 where the format has none
    log_time: int  # ns, when the recorder logged it


class Recording(Protocol):
    """An open recording; use as a context manager."""

    path: Path
    profile: str  # MCAP's profile ("ros2"), or "ros1"/"ros2" for a bag
    library: str  # the writing library, where the file says
    own: bool  # written by hapticli's recorder (its frame sequence numbers and definitions can be trusted)
    topics: dict[str, TopicInfo]

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        """Decoded messages of these topics, in file order (callers sort by stamp)."""

    def messages_and_columns(
        self, topics: Iterable[str], columnar: Iterable[str]
    ) -> tuple[list[Message], dict[str, Columns]]:
        """The messages of `topics`; of the `columnar` ones, those that can be decoded as arrays at once
        (session/columns.py) as Columns instead."""

    def log_times(self) -> Iterator[tuple[str, int, int]]:
        """(topic, log time ns, sequence) of every message, without decoding."""

    def metadata(self) -> dict[str, dict[str, str]]:
        """Named records of string pairs (MCAP metadata; a rosbag2 bag's custom data; else none)."""

    def attachments(self) -> list[tuple[str, str, bytes]]:
        """(name, media type, data) of every attachment (MCAP only)."""

    def __enter__(self) -> Recording: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...


def ros2_type(name: str) -> str:
    """'sensor_msgs/Imu' (ROS 1, some MCAP writers) -> 'sensor_msgs/msg/Imu'."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def is_recording_path(path: str | os.PathLike[str]) -> bool:
    """Whether a command's input names a recording (rather than a contacts or mesh file)."""
    p = Path(path)
    return p.is_dir() or p.suffix.lower() in (".mcap", *BAG_SUFFIXES)


def open_recording(path: str | os.PathLike[str]) -> Recording:
    """The recording at `path`: an MCAP file (by its magic bytes), a ROS 1 .bag, a rosbag2 directory or
    .db3 file; InputError for anything else."""
    p = Path(path)
    if p.is_dir() or p.suffix.lower() in BAG_SUFFIXES:
        from hapticli.session.bag import BagRecording

        return BagRecording(p)
    try:
        with open(p, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror}") from None
    if head != MCAP_MAGIC:
        raise InputError(f"{p}: not an MCAP file (nor a ROS 1 .bag or a rosbag2 directory)")
    from hapticli.session.mcap_file import McapRecording

    return McapRecording(p)
