"""The CRCs an MCAP file carries, checked before anything in it is believed.

A flipped bit inside a compressed chunk can still decompress into well-formed CDR, so a reader that does
not check it returns wrong numbers (an angular velocity of 1e180 rad/s) as if they were data. MCAP stores
three kinds of CRC32, each optional (0 = not written):
- every chunk's CRC of its uncompressed records (mcap's readers check it when asked: `validate_crcs`);
- the data section's CRC (DataEnd record), over every byte before it: chunks, and the schema, channel,
  metadata and attachment records between them (our writer stores it; many writers leave it 0);
- the summary's CRC (Footer record), over the summary section and the footer's own fields.
The summary and data CRCs are checked here, before any message is read; a mismatch of the data CRC is
then traced to the chunk that fails its own CRC, so that the error names the time range that is damaged.
Chunks are checked again while messages are read (files without a data CRC rely on that alone).
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader
from mcap.records import Chunk
from mcap.stream_reader import CRCValidationError, breakup_chunk

from hapticli.errors import InputError

MAGIC_SIZE = 8
# What a torn or corrupt record raises while being read, decompressed or decoded (lz4: RuntimeError; a
# garbled length: OverflowError; a garbled id: KeyError).
UNREADABLE = (
    McapError,
    struct.error,
    ValueError,
    RuntimeError,
    EOFError,
    OverflowError,
    IndexError,
    KeyError,
    zstandard.ZstdError,
)
_FOOTER = struct.Struct("<BQQQI")  # opcode, record length, summary_start, summary_offset_start, summary_crc
_DATA_END = struct.Struct("<BQI")  # opcode, record length, data_section_crc
_CHUNK_HEAD = struct.Struct("<QQQI")  # a chunk's message start and end time, uncompressed size and CRC
_BLOCK = 1 << 20  # bytes read at a time for a CRC


def damaged(path: str | os.PathLike[str], what: str) -> InputError:
    """The one error for a session whose bytes are not the ones written, pointing at the tool that saves
    what is intact."""
    return InputError(f"{path}: {what}: the file is damaged; `hapticli recover {path} -o FIXED.mcap` keeps the rest")


def chunk_damaged(
    path: str | os.PathLike[str], start_ns: int, end_ns: int, reader: McapReader, why: str = "fails its CRC"
) -> InputError:
    """A damaged chunk, named by the log-time range of its messages (also as seconds into the recording)."""
    summary = reader.get_summary()
    stats = summary.statistics if summary else None
    first = stats.message_start_time if stats else start_ns
    return damaged(
        path,
        f"the chunk of messages logged {start_ns / 1e9:.3f}..{end_ns / 1e9:.3f} s ({(start_ns - first) / 1e9:.1f}.."
        f"{(end_ns - first) / 1e9:.1f} s into the recording) {why}",
    )


def crc_error(path: str | os.PathLike[str], exc: CRCValidationError, reader: McapReader) -> InputError:
    """The error for mcap's CRC failure of a record met while reading."""
    r = exc.record
    if isinstance(r, Chunk):
        return chunk_damaged(path, r.message_start_time, r.message_end_time, reader)
    return damaged(path, f"a {type(r).__name__} record fails its CRC")


def _crc(f: BinaryIO, start: int, end: int, initial: int = 0) -> int:
    f.seek(start)
    crc, left = initial, end - start
    while left > 0:
        block = f.read(min(_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def check_file(f: BinaryIO, path: str | os.PathLike[str], reader: McapReader) -> None:
    """Check the summary and data-section CRCs of an MCAP file whose footer is present (InputError if
    either is stored and does not match)."""
    size = f.seek(0, os.SEEK_END)
    footer_at = size - MAGIC_SIZE - _FOOTER.size
    f.seek(footer_at)
    opcode, length, summary_start, _, summary_crc = _FOOTER.unpack(f.read(_FOOTER.size))
    if opcode != Opcode.FOOTER or length != _FOOTER.size - 9 or not 0 <= summary_start <= footer_at:
        raise damaged(path, "the footer record is malformed")
    section = summary_start or footer_at
    if summary_crc and _crc(f, section, footer_at + _FOOTER.size - 4) != summary_crc:
        raise damaged(path, "the summary (chunk and message indexes, statistics) fails its CRC")
    data_end_at = section - _DATA_END.size
    if data_end_at < MAGIC_SIZE:
        raise damaged(path, "there is no data-end record before the summary")
    f.seek(data_end_at)
    opcode, length, data_crc = _DATA_END.unpack(f.read(_DATA_END.size))
    if opcode != Opcode.DATA_END or length != 4:
        raise damaged(path, "there is no data-end record before the summary")
    if data_crc and _crc(f, 0, data_end_at) != data_crc:
        find_damaged_chunk(f, path, reader)
        raise damaged(path, "a schema, channel, metadata or attachment record fails the data section's CRC")


def find_damaged_chunk(f: BinaryIO, path: str | os.PathLike[str], reader: McapReader) -> None:
    """Raise the error naming the first chunk that fails its CRC, does not decompress or whose header
    disagrees with its index; return if every chunk is intact."""
    summary = reader.get_summary()
    for index in summary.chunk_indexes if summary else []:
        f.seek(index.chunk_start_offset + 1 + 8)
        size = index.chunk_length - 1 - 8  # the verified summary's length, not the chunk's own
        raw = f.read(size)
        why = None
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(raw)))
            records_at = _CHUNK_HEAD.size + 4 + len(chunk.compression.encode())
            (records_length,) = struct.unpack_from("<Q", raw, records_at)
            header = (chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size, chunk.compression)
            indexed = (index.message_start_time, index.message_end_time, index.uncompressed_size, index.compression)
            if records_length != size - records_at - 8 or header != indexed:
                why = "has a damaged header (it disagrees with the chunk index)"
            else:
                breakup_chunk(chunk, validate_crc=True)
        except CRCValidationError:
            why = "fails its CRC"
        except (*UNREADABLE, MemoryError):  # a garbled header or compressed stream (a size zstd believed)
            why = "does not decompress"
        if why is not None:
            raise chunk_damaged(path, index.message_start_time, index.message_end_time, reader, why)
