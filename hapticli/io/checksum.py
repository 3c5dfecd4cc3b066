"""The CRC-32 line that hapticli writes into its own contacts files, so that an altered or cut file is refused.

PLY and CSV carry no checksum of their own. hapticli's writers add one comment line, `comment hapticli crc32
XXXXXXXX (...)` in a PLY header or `# hapticli crc32 XXXXXXXX (...)` as a CSV's first line: the CRC-32 of
every other byte of the file. Other tools skip it as a comment. A file that has the line must match it; a
file without it (another tool's, or hapticli's from before) can only be checked for its structure.
"""

from __future__ import annotations

import re
import zlib

from hapticli.errors import InputError

_LINE = re.compile(rb"(?:comment|#) hapticli crc32 ([0-9a-f]{8})[^\n]*\n")


def sealed(prefix: str, before: bytes, after: bytes) -> bytes:
    """`before` + the checksum line (starting with `prefix`: 'comment' or '#') + `after`."""
    crc = zlib.crc32(before + after)
    return before + f"{prefix} hapticli crc32 {crc:08x} (the crc32 of every other byte of this file)\n".encode() + after


def verify(data: bytes, comments: list[tuple[int, str]], where: str) -> bool:
    """Check the file against its checksum line (True), or find it has none (False: another tool's file).

    `comments` are the file's comment lines as (byte offset, text). A file that mentions a crc32 in any of
    them must have a valid checksum line. The line says crc32 twice, so that one changed byte in it cannot
    pass the file off as one without a checksum (another tool's, or hapticli's before it wrote them)."""
    claimed = [offset for offset, text in comments if "crc32" in text]
    for offset in claimed:
        match = _LINE.match(data, offset)
        if match is not None:
            expected = int(match.group(1), 16)
            actual = zlib.crc32(data[: match.start()] + data[match.end() :])
            if actual != expected:
                raise InputError(
                    f"{where}: checksum mismatch (crc32 {actual:08x}, the file says {expected:08x}): "
                    "the file was altered or cut short"
                )
            return True
    if claimed:
        raise InputError(f"{where}: its checksum line is damaged: the file was altered")
    return False


def comment_lines(data: bytes, prefix: bytes) -> list[tuple[int, str]]:
    """(byte offset, text) of every line that starts with `prefix` (b'#': a CSV's comments)."""
    return [
        (m.start(), m.group().decode("utf-8", "replace"))
        for m in re.finditer(rb"^" + re.escape(prefix) + rb"[^\n]*", data, re.M)
    ]
