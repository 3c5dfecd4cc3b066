"""A strict PLY reader: every element's scalar properties as arrays, or one error naming what is wrong.

PLY (Turk 1994) as MeshLab, CloudCompare and Open3D write it: ASCII or binary of either byte order, any
elements in any order, scalar and list properties. Strict means that a file whose header does not describe
its body exactly is refused rather than read as something else: an element count that is not a
non-negative integer, a header without its newline, an unknown line or type, a property named twice, a
body shorter or longer than the header says, an ASCII line with the wrong number of values, a last line
without its newline (a truncated file).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

from hapticli.errors import InputError

TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
END_HEADER = b"end_header"


@dataclass
class Element:
    """An element of the header: its name, count, and properties as (name, type, list count type or None)."""

    name: str
    count: int
    properties: list[tuple[str, str, str | None]] = field(default_factory=list)

    @property
    def scalar(self) -> bool:
        return all(count is None for _, _, count in self.properties)


@dataclass
class Header:
    format: str
    elements: list[Element]
    comments: list[tuple[int, str]]  # (byte offset of the line, its text after 'comment ')
    body_start: int


def parse_header(data: bytes, where: str) -> Header:
    """The header of a PLY file (which starts with 'ply'), checked line by line."""
    lines, offset, end = [], 0, -1
    while end < 0:
        newline = data.find(b"\n", offset)
        if newline < 0:
            what = "ends in its header" if data.find(END_HEADER, offset) < 0 else "has no newline after end_header"
            raise InputError(f"{where}: PLY file {what}")
        line = data[offset:newline].rstrip(b"\r")
        if line == END_HEADER:
            end = newline + 1
        else:
            lines.append((offset, line))
        offset = newline + 1
    try:
        text = [(o, line.decode("ascii")) for o, line in lines]
    except UnicodeDecodeError:
        raise InputError(f"{where}: PLY header is not ASCII text") from None
    if not text or text[0][1] != "ply":
        raise InputError(f"{where}: not a PLY file (its first line is not 'ply')")
    fmt, elements, comments = None, [], []
    for number, (o, line) in enumerate(text[1:], start=2):
        words = line.split()
        at = f"{where}: PLY header line {number}"
        if not words:
            raise InputError(f"{at} is empty")
        if words[0] in ("comment", "obj_info"):
            comments.append((o, line[len(words[0]) + 1 :]))
        elif words[0] == "format":
            if fmt is not None or len(words) != 3 or words[1] not in FORMATS or words[2] != "1.0":
                raise InputError(f"{at}: bad format line '{line}' (expected e.g. 'format binary_little_endian 1.0')")
            fmt = words[1]
        elif words[0] == "element":
            elements.append(_element(words, at, elements))
        elif words[0] == "property":
            if not elements:
                raise InputError(f"{at}: property before any element")
            elements[-1].properties.append(_property(words, at, elements[-1]))
        else:
            raise InputError(f"{at}: unknown keyword '{words[0]}'")
    if fmt is None:
        raise InputError(f"{where}: PLY header has no format line")
    return Header(fmt, elements, comments, end)


def _element(words: list[str], at: str, elements: list[Element]) -> Element:
    if len(words) != 3:
        raise InputError(f"{at}: expected 'element NAME COUNT', got '{' '.join(words)}'")
    name, count = words[1], words[2]
    if not count.isdecimal():
        raise InputError(f"{at}: element {name} count '{count}' is not a non-negative integer")
    if any(e.name == name for e in elements):
        raise InputError(f"{at}: element {name} declared twice")
    return Element(name, int(count))


def _property(words: list[str], at: str, element: Element) -> tuple[str, str, str | None]:
    if len(words) >= 2 and words[1] == "list":
        if len(words) != 5 or words[2] not in TYPES or words[3] not in TYPES:
            raise InputError(f"{at}: expected 'property list COUNT_TYPE ITEM_TYPE NAME', got '{' '.join(words)}'")
        if TYPES[words[2]][0] == "f":
            raise InputError(f"{at}: list count type {words[2]} is not an integer type")
        prop = (words[4], TYPES[words[3]], TYPES[words[2]])
    else:
        if len(words) != 3 or words[1] not in TYPES:
            raise InputError(f"{at}: expected 'property TYPE NAME' with a PLY type, got '{' '.join(words)}'")
        prop = (words[2], TYPES[words[1]], None)
    if any(p[0] == prop[0] for p in element.properties):
        raise InputError(f"{at}: property {prop[0]} of element {element.name} declared twice")
    return prop


def read_elements(data: bytes, header: Header, where: str) -> dict[str, dict[str, np.ndarray]]:
    """Every element's scalar properties (lists are read past, not kept), checking the body's size."""
    body = data[header.body_start :]
    if header.format == "ascii":
        return _ascii(body, header.elements, where)
    return _binary(body, header.elements, FORMATS[header.format], where)


def _ascii(body: bytes, elements: list[Element], where: str) -> dict[str, dict[str, np.ndarray]]:
    if body and not body.endswith(b"\n"):
        raise InputError(f"{where}: PLY body ends in the middle of a line (truncated?)")
    try:
        lines = [line.split() for line in body.decode("ascii").splitlines() if line.strip()]
    except UnicodeDecodeError:
        raise InputError(f"{where}: ASCII PLY body is not ASCII text") from None
    expected = sum(e.count for e in elements)
    if len(lines) != expected:
        counts = ", ".join(f"{e.count} {e.name}" for e in elements)
        more = "more" if len(lines) > expected else "fewer"
        raise InputError(
            f"{where}: PLY header says {counts} ({expected} lines) but the body holds {more}: {len(lines)}"
        )
    out, first = {}, 0
    for e in elements:
        rows = lines[first : first + e.count]
        first += e.count
        out[e.name] = _ascii_element(rows, e, where)
    return out


def _ascii_element(rows: list[list[str]], e: Element, where: str) -> dict[str, np.ndarray]:
    scalars = [i for i, p in enumerate(e.properties) if p[2] is None]
    values = np.empty((len(rows), len(scalars)))
    for r, words in enumerate(rows):
        at, picked = 0, []
        try:
            for name, _, count in e.properties:
                if count is None:
                    picked.append(float(words[at]))
                    at += 1
                else:
                    n = int(words[at])
                    if n < 0:
                        raise ValueError(f"negative list length {n} for {name}")
                    at += 1 + n
        except (ValueError, IndexError) as exc:
            raise InputError(f"{where}: PLY {e.name} {r + 1}: bad or missing value ({exc})") from None
        if at != len(words):
            raise InputError(f"{where}: PLY {e.name} {r + 1} has {len(words)} values, the header says {at}")
        values[r] = picked
    return {e.properties[i][0]: values[:, k] for k, i in enumerate(scalars)}


def _binary(body: bytes, elements: list[Element], endian: str, where: str) -> dict[str, dict[str, np.ndarray]]:
    out, offset = {}, 0
    for e in elements:
        if not e.properties:
            out[e.name] = {}
        elif e.scalar:
            dtype = np.dtype([(name, endian + kind) for name, kind, _ in e.properties])
            size = dtype.itemsize * e.count
            if len(body) - offset < size:
                raise InputError(f"{where}: PLY says {e.count} {e.name} but the file ends before them (truncated?)")
            rows = np.frombuffer(body, dtype=dtype, count=e.count, offset=offset)
            out[e.name] = {name: rows[name].astype(float) for name, _, _ in e.properties}
            offset += size
        else:
            offset = _skip_lists(body, offset, e, endian, where)
            out[e.name] = {}
    if offset != len(body):
        raise InputError(
            f"{where}: PLY body is {len(body) - offset} bytes longer than its header says "
            f"({', '.join(f'{e.count} {e.name}' for e in elements)})"
        )
    return out


def _skip_lists(body: bytes, offset: int, e: Element, endian: str, where: str) -> int:
    """Walk past an element with list properties (their sizes are only known one instance at a time)."""
    try:
        for _ in range(e.count):
            for _, kind, count in e.properties:
                if count is None:
                    offset += np.dtype(kind).itemsize
                else:
                    (n,) = struct.unpack_from(endian + np.dtype(count).char, body, offset)
                    if n < 0:
                        raise InputError(f"{where}: PLY {e.name} has a negative list length")
                    offset += np.dtype(count).itemsize + n * np.dtype(kind).itemsize
    except struct.error:
        raise InputError(f"{where}: PLY says {e.count} {e.name} but the file ends before them (truncated?)") from None
    if offset > len(body):
        raise InputError(f"{where}: PLY says {e.count} {e.name} but the file ends before them (truncated?)")
    return offset
