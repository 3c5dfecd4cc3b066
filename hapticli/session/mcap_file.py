"""McapRecording: an MCAP file of any ROS 2 writer, its CRCs checked, read through the mcap library.

A file without its footer (a recorder that was killed) is refused with a pointer to `hapticli recover`
instead of silently reading a prefix of it; so is a file whose bytes fail a CRC (session/integrity.py).
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from mcap.decoder import DecoderFactory as McapDecoderFactory
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import CRCValidationError
from mcap_ros2.decoder import DecoderFactory

from hapticli.errors import InputError
from hapticli.session import cdr, integrity, schema
from hapticli.session.columns import Columns, decode_columns
from hapticli.session.integrity import UNREADABLE
from hapticli.session.recording import MCAP_MAGIC, Message, TopicInfo, ros2_type


def corrupt(path: str | os.PathLike[str], what: str, exc: BaseException) -> InputError:
    """The one error for an unreadable part of a session, pointing at the tool that saves the rest."""
    return InputError(f"{path}: {what} ({exc}); `hapticli recover {path} -o FIXED.mcap` saves the rest")


class _ClampedFile(io.BufferedReader):
    """A file whose reads never ask for more than is left: in a damaged file a garbled record length must
    not make the reader allocate gigabytes (CPython allocates what read(n) asks for) before it comes up
    short."""

    def __init__(self, path: Path) -> None:
        super().__init__(io.FileIO(path, "rb"))
        self._size = os.fstat(self.fileno()).st_size

    def read(self, size: int | None = -1) -> bytes:
        if size is not None and size > 0:
            size = min(size, max(0, self._size - self.tell()))
            if size == 0:
                return b""
        return super().read(size)


def open_session(path: str | os.PathLike[str]) -> tuple[BinaryIO, McapReader]:
    """Open a complete MCAP file whose stored CRCs match; InputError for anything else (the caller closes
    the stream)."""
    p = Path(path)
    try:
        f = _ClampedFile(p)
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror}") from None
    try:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise InputError(f"{p}: not an MCAP file")
        f.seek(-len(MCAP_MAGIC), os.SEEK_END)
        if f.tell() < len(MCAP_MAGIC) or f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise InputError(
                f"{p}: truncated MCAP file (no footer; was the recorder killed?): "
                f"repair it with `hapticli recover {p} -o FIXED.mcap`"
            )
        f.seek(0)
        reader = make_reader(f, validate_crcs=True)
        integrity.check_file(f, p, reader)
        reader.get_summary()  # reads and checks the footer and summary now, not half-way through
    except (*UNREADABLE, OSError) as exc:
        f.close()
        raise corrupt(p, "corrupt MCAP file", exc) from None
    except BaseException:
        f.close()
        raise
    return f, reader


class _OwnSchemaDecoderFactory(McapDecoderFactory):
    """CDR messages of the types our writer uses: the per-frame ones (IMU, joint states) by session/cdr.py's
    fixed-layout readers (light views of the fields the loader reads), the rest through the rosbags
    typestore's generated deserialisers (a quarter of mcap_ros2's dynamic decoder's time). Only for a
    schema whose definition is exactly the one we write; anything else goes on to mcap_ros2's decoder,
    which follows the file's own definitions. A message that is not little-endian CDR goes to rosbags."""

    def decoder_for(self, message_encoding: str, schema_record: Schema | None):
        if not _ours(message_encoding, schema_record):
            return None
        name = schema_record.name
        store = schema.typestore()
        fixed = cdr.READERS.get(name)
        if fixed is None:
            return lambda data: store.deserialize_cdr(data, name)
        return lambda data: fixed(data) if data[:4] == cdr.ENCAPSULATION else store.deserialize_cdr(data, name)


_OUR_TYPES = {t.msgtype for t in schema.TOPICS}


def _ours(message_encoding: str, schema_record: Schema | None) -> bool:
    """Whether a channel carries CDR messages of a definition exactly as our writer writes it."""
    return (
        message_encoding == "cdr"
        and schema_record is not None
        and schema_record.encoding == "ros2msg"
        and schema_record.name in _OUR_TYPES
        and schema_record.data == schema.msgdef(schema_record.name).encode()
    )


class McapRecording:
    """An MCAP file opened for reading (see session/recording.py's Recording)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._decoders: dict[int, Callable[[bytes], Any]] = {}  # by channel id
        # a file's own factories: mcap_ros2's caches its decoders by schema id, which is per file
        self._factories = (_OwnSchemaDecoderFactory(), DecoderFactory())
        self._file, self._reader = open_session(path)
        try:
            self._index()
        except BaseException:
            self._file.close()
            raise

    def _index(self) -> None:
        try:
            header = self._reader.get_header()
            summary = self._reader.get_summary()
        except UNREADABLE as exc:
            raise corrupt(self.path, "corrupt MCAP file", exc) from None
        self.profile, self.library = header.profile, header.library
        channels = summary.channels if summary else {}
        counts = summary.statistics.channel_message_counts if summary and summary.statistics else {}
        schemas = summary.schemas if summary else {}
        self.topics: dict[str, TopicInfo] = {}
        for cid, c in channels.items():
            name = schemas[c.schema_id].name if c.schema_id in schemas else ""
            n = counts.get(cid, 0) + (self.topics[c.topic].count if c.topic in self.topics else 0)
            self.topics[c.topic] = TopicInfo(ros2_type(name), n)
        self.own = "hapticli" in self.metadata()

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        # with no columnar topic, every record comes decoded
        yield from self._read(topics, set())  # type: ignore[misc]

    def messages_and_columns(
        self, topics: Iterable[str], columnar: Iterable[str]
    ) -> tuple[list[Message], dict[str, Columns]]:
        """The messages of `topics`, those of `columnar` topics written in one of our fixed layouts as
        Columns (in one pass over the file); a columnar topic that keeps to no single layout comes back
        as messages."""
        columnar = set(columnar)
        messages: list[Message] = []
        raw: dict[str, tuple[Schema, Channel, list[McapMessage]]] = {}
        for kept in self._read(topics, columnar):
            if isinstance(kept, Message):
                messages.append(kept)
            else:
                schema_record, channel, message = kept
                raw.setdefault(channel.topic, (schema_record, channel, []))[2].append(message)
        columns = {}
        decoded = {m.topic for m in messages}
        for topic, (schema_record, channel, records) in raw.items():
            found = None
            if topic not in decoded:  # one definition of ours, not mixed with others
                found = decode_columns(
                    schema_record.name,
                    [r.data for r in records],
                    [r.sequence for r in records],
                    [r.log_time for r in records],
                )
            if found is None:
                decode = self._decoder(channel, schema_record)
                with self._decoding():
                    messages.extend(Message(topic, decode(r.data), r.sequence, r.log_time) for r in records)
            else:
                columns[topic] = found
        return messages, columns

    def _read(
        self, topics: Iterable[str], columnar: set[str]
    ) -> Iterator[Message | tuple[Schema, Channel, McapMessage]]:
        """Every record of `topics` in file order (a log-time merge costs a fifth of the read time;
        callers sort by stamp): decoded, or left raw where its topic is columnar and its definition ours."""
        with self._decoding():
            for schema_record, channel, message in self._reader.iter_messages(
                topics=list(topics), log_time_order=False
            ):
                if channel.topic in columnar and _ours(channel.message_encoding, schema_record):
                    yield schema_record, channel, message
                else:
                    decoded = self._decoder(channel, schema_record)(message.data)
                    yield Message(channel.topic, decoded, message.sequence, message.log_time)

    @contextlib.contextmanager
    def _decoding(self) -> Iterator[None]:
        """A failed CRC or a record that does not decode, as the one error that locates the damage."""
        try:
            yield
        except CRCValidationError as exc:
            raise integrity.crc_error(self.path, exc, self._reader) from None
        except (*UNREADABLE, MemoryError) as exc:  # MemoryError: a garbled size the decompressor believed
            raise self._unreadable("cannot decode messages", exc) from None

    def _decoder(self, channel: Channel, schema_record: Schema | None) -> Callable[[bytes], Any]:
        """The decoder of a channel's messages (as the mcap reader picks it: the first factory's that has one)."""
        decoder = self._decoders.get(channel.id)
        if decoder is None:
            for factory in self._factories:
                decoder = factory.decoder_for(channel.message_encoding, schema_record)
                if decoder is not None:
                    break
            else:
                raise InputError(
                    f"{self.path}: no decoder for {channel.topic}'s encoding {channel.message_encoding!r} "
                    "(hapticli reads CDR-encoded ROS 2 messages)"
                )
            self._decoders[channel.id] = decoder
        return decoder

    def log_times(self) -> Iterator[tuple[str, int, int]]:
        try:
            for _, channel, message in self._reader.iter_messages(log_time_order=False):
                yield channel.topic, message.log_time, message.sequence
        except CRCValidationError as exc:
            raise integrity.crc_error(self.path, exc, self._reader) from None
        except (*UNREADABLE, MemoryError) as exc:
            raise self._unreadable("cannot read messages", exc) from None

    def _unreadable(self, what: str, exc: BaseException) -> InputError:
        """A record that does not decode: the damaged chunk's time range if a chunk is the cause."""
        try:
            integrity.find_damaged_chunk(self._file, self.path, self._reader)
        except InputError as located:
            return located
        return corrupt(self.path, what, exc)

    def metadata(self) -> dict[str, dict[str, str]]:
        try:
            return {m.name: dict(m.metadata) for m in self._reader.iter_metadata()}
        except UNREADABLE as exc:
            raise corrupt(self.path, "cannot read metadata", exc) from None

    def attachments(self) -> list[tuple[str, str, bytes]]:
        try:
            return [(a.name, a.media_type, bytes(a.data)) for a in self._reader.iter_attachments()]
        except UNREADABLE as exc:
            raise corrupt(self.path, "cannot read attachments", exc) from None

    def __enter__(self) -> McapRecording:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._file.close()
