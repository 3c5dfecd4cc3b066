"""Ros2Mcap: an MCAP file of ROS 2 messages as rosbag2 writes them, for every file hapticli writes (the
recorder's sessions, `export`'s results).

mcap's own Writer rather than mcap_ros2's, for what that one cannot do: the data section's CRC (so that a
reader can tell a damaged metadata record from a good one), channels with their QoS metadata, one schema
record per message type. Messages come either already CDR-encoded (session/cdr.py) or as dicts that
mcap_ros2's encoder turns into CDR from the type's definition.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, BinaryIO

import mcap
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

from hapticli import __version__
from hapticli.session import schema
from hapticli.session.schema import Topic


class Ros2Mcap:
    """A ROS 2 profile MCAP writer on an open binary stream; schemas of `types` are written up front."""

    def __init__(self, stream: BinaryIO, chunk_size: int, types: Iterable[str] = ()) -> None:
        self.mcap = Writer(
            stream, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True
        )
        self.mcap.start(profile="ros2", library=f"hapticli {__version__}, mcap-python/{mcap.__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}  # msgtype -> mcap_ros2's encoder of its definition
        for msgtype in types:
            self._schema(msgtype)

    def _schema(self, msgtype: str) -> int:
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self.mcap.register_schema(msgtype, "ros2msg", schema.msgdef(msgtype).encode())
        return self._schemas[msgtype]

    def write(self, topic: Topic, msg: dict[str, Any] | bytes, ns: int, sequence: int = 0) -> None:
        """One message, log and publish time `ns`; a topic's channel is registered with its first message,
        with the QoS its publisher offers."""
        if not isinstance(msg, bytes):
            encode = self._encoders.get(topic.msgtype)
            if encode is None:
                encode = serialize_dynamic(topic.msgtype, schema.msgdef(topic.msgtype))[topic.msgtype]
                self._encoders[topic.msgtype] = encode
            msg = encode(msg)
        channel = self._channels.get(topic.name)
        if channel is None:
            qos = {"offered_qos_profiles": schema.offered_qos(topic)}
            channel = self.mcap.register_channel(topic.name, "cdr", self._schema(topic.msgtype), qos)
            self._channels[topic.name] = channel
        self.mcap.add_message(channel, log_time=ns, data=msg, publish_time=ns, sequence=sequence)
