"""recover: rewrite every readable record of an MCAP file that lost its footer into a valid file.

A recorder killed mid-write leaves a file that ends without summary, footer and closing magic, often in
the middle of a chunk. mcap's StreamReader reads records front to back without needing the footer; the
readable prefix (header, schemas, channels, metadata, attachments, every complete chunk whose CRC checks)
is copied record by record, messages as raw CDR bytes (nothing is re-encoded), into a new file that gets
indexes and a footer. The torn tail is dropped.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from mcap.records import Attachment, Channel, Chunk, Footer, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output
from hapticli.session.integrity import UNREADABLE
from hapticli.session.recording import MCAP_MAGIC as MAGIC


@dataclass
class Recovery:
    messages: Counter[str] = field(default_factory=Counter)  # saved messages per topic
    metadata: int = 0
    attachments: int = 0
    complete: bool = False  # reading reached the input's footer (the file was not truncated)
    torn_chunks: int = 0  # chunks read whole but failing their CRC or decompression (dropped)
    orphans: int = 0  # messages on a channel whose record was lost (dropped)
    bytes_kept: int = 0  # the input's readable prefix
    bytes_total: int = 0
    stopped_by: str = ""  # why reading stopped before the footer, if it did

    @property
    def total(self) -> int:
        return sum(self.messages.values())


class _Copier:
    """Writes records into the new file, renumbering schemas and channels as the writer assigns ids."""

    def __init__(self, writer: Writer, result: Recovery) -> None:
        self.writer = writer
        self.result = result
        self.schemas: dict[int, int] = {0: 0}  # old id -> new id (0: no schema)
        self.channels: dict[int, tuple[int, str]] = {}  # old id -> (new id, topic)

    def copy(self, record: McapRecord) -> None:
        r = self.result
        if isinstance(record, Schema):
            if record.id not in self.schemas:  # the summary repeats schemas and channels
                self.schemas[record.id] = self.writer.register_schema(record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            if record.id not in self.channels and record.schema_id in self.schemas:
                new = self.writer.register_channel(
                    record.topic, record.message_encoding, self.schemas[record.schema_id], dict(record.metadata)
                )
                self.channels[record.id] = (new, record.topic)
        elif isinstance(record, Message):
            if record.channel_id not in self.channels:
                r.orphans += 1
                return
            new, topic = self.channels[record.channel_id]
            self.writer.add_message(new, record.log_time, record.data, record.publish_time, record.sequence)
            r.messages[topic] += 1
        elif isinstance(record, Metadata):
            self.writer.add_metadata(record.name, dict(record.metadata))
            r.metadata += 1
        elif isinstance(record, Attachment):
            self.writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
            r.attachments += 1


def recover(broken: str | os.PathLike[str], fixed: str | os.PathLike[str]) -> Recovery:
    """Copy what can be read of `broken` into the valid MCAP file `fixed` (written atomically)."""
    src = Path(broken)
    try:
        f = open(src, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise InputError(f"cannot read {src}: {exc.strerror}") from None
    result = Recovery(bytes_total=src.stat().st_size)
    with f:
        if f.read(len(MAGIC)) != MAGIC:
            raise InputError(f"{src}: not an MCAP file")
        f.seek(0)
        records = StreamReader(f, emit_chunks=True, record_size_limit=result.bytes_total).records
        try:
            first = next(records)
        except (*UNREADABLE, StopIteration):
            first = None
        if not isinstance(first, Header):
            raise InputError(f"{src}: no readable MCAP header; nothing to recover")
        try:
            with atomic_output(fixed) as tmp, open(tmp, "wb") as out:
                writer = Writer(out, compression=CompressionType.ZSTD, enable_data_crcs=True)
                writer.start(profile=first.profile, library=first.library)
                _copy(records, f, _Copier(writer, result))
                writer.finish()
        except OSError as exc:  # reading errors end _copy's loop; this one is the output's
            raise InputError(f"cannot write {fixed}: {exc.strerror or exc}") from None
    return result


def _copy(records: Iterator[McapRecord], f: BinaryIO, copier: _Copier) -> None:
    """Copy records until the footer or the first one that cannot be read (a torn tail)."""
    result = copier.result
    result.bytes_kept = f.tell()
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except (*UNREADABLE, OSError) as exc:
            result.stopped_by = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            return
        if isinstance(record, Footer):
            result.complete = True
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except UNREADABLE:
                result.torn_chunks += 1
                continue
            for r in inner:
                copier.copy(r)
        else:
            copier.copy(record)
        result.bytes_kept = f.tell()
