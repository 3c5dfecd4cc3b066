"""Issue 18, case 1: bytes flipped inside a compressed chunk are never read as good data.

Every command that loads a session checks the CRCs the file stores (chunks, data section, summary) and
stops with one line that names the damaged chunk's time range and points to `hapticli recover`; a file
without a data-section CRC (another writer's, or one rewritten by `recover`) still has its chunks checked.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.session.reader import load_session
from hapticli.session.recover import recover


def _chunks(path: Path) -> list:
    with open(path, "rb") as f:
        return make_reader(f).get_summary().chunk_indexes


def flip_inside_chunk(source: Path, target: Path, which: int, count: int = 16) -> tuple[float, float]:
    """Copy `source` with `count` bytes inverted in the middle of chunk `which`'s compressed data; the
    chunk's log-time range in s."""
    index = _chunks(source)[which]
    data = bytearray(source.read_bytes())
    middle = index.chunk_start_offset + index.chunk_length // 2
    for k in range(middle, middle + count):
        data[k] ^= 0xFF
    target.write_bytes(bytes(data))
    return index.message_start_time / 1e9, index.message_end_time / 1e9


def _one_line_error(args: list[str]) -> str:
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, (args, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_the_writer_stores_every_crc(recorded: Path) -> None:
    """What the checks rely on: chunk CRCs, the data section's and the summary's, all non-zero."""
    with open(recorded, "rb") as f:
        records = list(StreamReader(f, emit_chunks=True).records)
    chunks = [r for r in records if type(r).__name__ == "Chunk"]
    (data_end,) = [r for r in records if type(r).__name__ == "DataEnd"]
    (footer,) = [r for r in records if type(r).__name__ == "Footer"]
    assert len(chunks) >= 3 and all(c.uncompressed_crc for c in chunks)
    assert data_end.data_section_crc and footer.summary_crc


@pytest.mark.parametrize("command", ["detect", "reconstruct", "info --require imu,joints", "info"])
def test_flipped_chunk_bytes_stop_every_command_with_the_chunks_time_range(
    recorded: Path, tmp_path: Path, command: str
) -> None:
    damaged = tmp_path / "damaged.mcap"
    start, end = flip_inside_chunk(recorded, damaged, which=len(_chunks(recorded)) // 2)
    args = command.split()
    extra = {"detect": ["-o", str(tmp_path / "c.ply")], "reconstruct": ["-o", str(tmp_path / "m.stl")]}
    message = _one_line_error([args[0], str(damaged), *args[1:], *extra.get(args[0], [])])
    assert f"the chunk of messages logged {start:.3f}..{end:.3f} s" in message, message
    assert "fails its CRC" in message or "does not decompress" in message
    assert f"hapticli recover {damaged}" in message
    assert not (tmp_path / "c.ply").exists() and not (tmp_path / "m.stl").exists()


def _rewrite_uncompressed(source: Path, target: Path) -> None:
    """The same records in uncompressed chunks and without a data-section CRC (as many writers leave it):
    flipped bytes in a chunk then always "decompress", and only the chunk's CRC can tell."""
    with open(source, "rb") as f, open(target, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out, chunk_size=64 * 1024, compression=CompressionType.NONE, enable_data_crcs=False)
        writer.start("ros2", "test")
        summary = reader.get_summary()
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {
            cid: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], dict(c.metadata))
            for cid, c in summary.channels.items()
        }
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, dict(m.metadata))
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()


def test_without_a_data_crc_the_chunk_crc_still_catches_it(recorded: Path, tmp_path: Path) -> None:
    plain, damaged = tmp_path / "plain.mcap", tmp_path / "damaged.mcap"
    _rewrite_uncompressed(recorded, plain)
    assert len(load_session(plain).imu.t) == len(load_session(recorded).imu.t)
    start, end = flip_inside_chunk(plain, damaged, which=1)
    with pytest.raises(InputError, match=rf"logged {start:.3f}\.\.{end:.3f} s .*fails its CRC.*hapticli recover"):
        load_session(damaged)


@pytest.mark.parametrize("data_crc", [True, False])
def test_a_garbled_length_is_refused_without_allocating_it(recorded: Path, tmp_path: Path, data_crc: bool) -> None:
    """A chunk whose records claim 2^62 bytes: one line naming the chunk, not a MemoryError (the reader
    never asks the OS for more than the file holds)."""
    source = recorded
    if not data_crc:
        source = tmp_path / "plain.mcap"
        _rewrite_uncompressed(recorded, source)
    index = _chunks(source)[1]
    data = bytearray(source.read_bytes())
    at = index.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4  # opcode, length, start, end, size, crc
    (n,) = struct.unpack_from("<I", data, at)  # the compression name's length
    struct.pack_into("<Q", data, at + 4 + n, 1 << 62)
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    start, end = index.message_start_time / 1e9, index.message_end_time / 1e9
    with pytest.raises(InputError, match=rf"logged {start:.3f}\.\.{end:.3f} s .*hapticli recover"):
        load_session(damaged)


def test_recover_saves_the_intact_chunks_of_a_damaged_session(recorded: Path, tmp_path: Path) -> None:
    """What the error points to works: every chunk but the damaged one is kept, and the result loads."""
    damaged, fixed = tmp_path / "damaged.mcap", tmp_path / "fixed.mcap"
    flip_inside_chunk(recorded, damaged, which=1)
    result = recover(damaged, fixed)
    assert result.torn_chunks == 1
    whole, saved = load_session(recorded), load_session(fixed)
    assert 0 < len(saved.imu.t) < len(whole.imu.t)
    with open(fixed, "rb") as f:  # and the saved file is as protected as a recorded one
        (data_end,) = [r for r in StreamReader(f).records if type(r).__name__ == "DataEnd"]
    assert data_end.data_section_crc


def test_a_damaged_metadata_record_is_refused(recorded: Path, tmp_path: Path) -> None:
    """The arm file is in a metadata record, outside every chunk: only the data-section CRC covers it (one
    digit changed would move every contact)."""
    data = bytearray(recorded.read_bytes())
    at = data.index(b"spring_length = 0.015") + len(b"spring_length = 0.0")
    data[at] = ord("9")  # 0.015 -> 0.095, still a valid arm file
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    message = _one_line_error(["detect", str(damaged), "-o", str(tmp_path / "c.ply")])
    assert "metadata" in message and "data section's CRC" in message and "hapticli recover" in message
