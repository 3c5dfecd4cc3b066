"""Oriented contacts on disk: PLY (x y z nx ny nz t confidence) and CSV with a header.

PLY is what MeshLab, CloudCompare and Open3D read; CSV is for shell pipelines. Readers accept ASCII and
binary PLY with any extra vertex properties (kept in `extra`, ignored by reconstruction), and CSV whose
header names at least x,y,z,nx,ny,nz. Units are metres, the frame is the robot's base frame.
"""

from __future__ import annotations

import csv
import io
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output

log = logging.getLogger(__name__)

REQUIRED = ("x", "y", "z", "nx", "ny", "nz")
OPTIONAL = ("t", "confidence")

_PLY_TYPES = {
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


@dataclass
class Contacts:
    """Contact positions (N,3) and unit outward surface normals (N,3), with optional time and confidence."""

    points: np.ndarray
    normals: np.ndarray
    t: np.ndarray | None = None
    confidence: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, keep: np.ndarray) -> Contacts:
        """The contacts selected by a boolean mask or index array."""

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[keep]

        return Contacts(
            self.points[keep],
            self.normals[keep],
            pick(self.t),
            pick(self.confidence),
            {k: v[keep] for k, v in self.extra.items()},
        )


def _from_columns(columns: dict[str, np.ndarray], where: str) -> Contacts:
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise InputError(
            f"{where}: missing column(s) {','.join(missing)} (found {','.join(columns) or 'none'}; "
            f"need {','.join(REQUIRED)})"
        )
    points = np.column_stack([columns[c] for c in REQUIRED[:3]]).astype(float)
    normals = np.column_stack([columns[c] for c in REQUIRED[3:]]).astype(float)
    extra = {k: np.asarray(v, dtype=float) for k, v in columns.items() if k not in REQUIRED + OPTIONAL}
    if extra:
        log.info("%s: ignoring extra column(s) %s", where, ", ".join(extra))
    return Contacts(
        points,
        normals,
        columns["t"].astype(float) if "t" in columns else None,
        columns["confidence"].astype(float) if "confidence" in columns else None,
        extra,
    )


def _read_ply(data: bytes, where: str) -> Contacts:
    end = data.find(b"end_header")
    if end < 0:
        raise InputError(f"{where}: PLY header has no end_header")
    body_start = data.index(b"\n", end) + 1
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt = None
    elements: list[tuple[str, int, list[tuple[str, str]]]] = []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property":
            if not elements:
                raise InputError(f"{where}: PLY property before any element")
            if words[1] == "list":
                elements[-1][2].append((words[-1], "list"))
            elif words[1] in _PLY_TYPES:
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]]))
            else:
                raise InputError(f"{where}: unknown PLY property type '{words[1]}'")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{where}: unknown PLY format '{fmt}'")
    if not elements or elements[0][0] != "vertex":
        raise InputError(f"{where}: PLY has no vertex element first")
    _, count, props = elements[0]
    if any(kind == "list" for _, kind in props):
        raise InputError(f"{where}: PLY vertex element has list properties; expected scalar x y z nx ny nz")
    body = data[body_start:]
    if fmt == "ascii":
        text = [line.split() for line in body.decode("ascii", errors="replace").splitlines() if line.strip()]
        if len(text) < count or any(len(words) < len(props) for words in text[:count]):
            raise InputError(f"{where}: PLY says {count} vertices but the body holds fewer")
        try:
            rows = np.array([[float(v) for v in words[: len(props)]] for words in text[:count]], dtype=float)
        except ValueError as exc:
            raise InputError(f"{where}: bad number in PLY body: {exc}") from None
        rows = rows.reshape(count, len(props))
        columns = {name: rows[:, i] for i, (name, _) in enumerate(props)}
    else:
        endian = "<" if fmt == "binary_little_endian" else ">"
        dtype = np.dtype([(name, endian + kind) for name, kind in props])
        if len(body) < dtype.itemsize * count:
            raise InputError(f"{where}: PLY says {count} vertices but the file is truncated")
        arr = np.frombuffer(body, dtype=dtype, count=count)
        columns = {name: arr[name].astype(float) for name, _ in props}
    return _from_columns(columns, where)


def _read_csv(text: str, where: str) -> Contacts:
    rows = list(csv.reader(line for line in io.StringIO(text) if line.strip() and not line.startswith("#")))
    if not rows:
        raise InputError(f"{where}: empty file")
    header = [h.strip().lower() for h in rows[0]]
    if not any(h in REQUIRED for h in header):
        raise InputError(f"{where}: CSV needs a header naming {','.join(REQUIRED)}, got '{','.join(rows[0])}'")
    try:
        values = np.array([[float(v) for v in row] for row in rows[1:]], dtype=float).reshape(-1, len(header))
    except ValueError as exc:
        raise InputError(f"{where}: bad CSV row: {exc}") from None
    return _from_columns({h: values[:, i] for i, h in enumerate(header)}, where)


def read_contacts(path: str | Path) -> Contacts:
    """Read a PLY or CSV contacts file (by content: PLY starts with 'ply'), or '-' for CSV on stdin."""
    where = str(path)
    if where == "-":
        data = sys.stdin.buffer.read()
    else:
        try:
            data = Path(path).read_bytes()
        except OSError as exc:
            raise InputError(f"{where}: cannot read: {exc.strerror}") from None
    if not data.strip():
        raise InputError(f"{where}: empty file")
    if data.startswith(b"ply"):
        return _read_ply(data, where)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a PLY or CSV contacts file") from None
    return _read_csv(text, where)


def _columns(contacts: Contacts) -> dict[str, np.ndarray]:
    cols = {name: contacts.points[:, i] for i, name in enumerate(REQUIRED[:3])}
    cols.update({name: contacts.normals[:, i] for i, name in enumerate(REQUIRED[3:])})
    if contacts.t is not None:
        cols["t"] = contacts.t
    if contacts.confidence is not None:
        cols["confidence"] = contacts.confidence
    return cols


def write_contacts_csv(stream: IO[str], contacts: Contacts) -> None:
    cols = _columns(contacts)
    stream.write(",".join(cols) + "\n")
    for row in np.column_stack(list(cols.values())) if len(contacts) else []:
        stream.write(",".join(f"{v:.9g}" for v in row) + "\n")


def write_contacts(path: str | Path, contacts: Contacts) -> None:
    """Binary little-endian PLY (doubles), or CSV when the name ends in .csv, or CSV on stdout for '-'."""
    if str(path) == "-":
        write_contacts_csv(sys.stdout, contacts)
        return
    with atomic_output(path) as tmp:
        if str(path).lower().endswith(".csv"):
            with open(tmp, "w", encoding="utf-8", newline="") as f:
                write_contacts_csv(f, contacts)
            return
        cols = _columns(contacts)
        header = [
            "ply",
            "format binary_little_endian 1.0",
            "comment hapticli oriented contacts (metres)",
            f"element vertex {len(contacts)}",
        ]
        header += [f"property double {name}" for name in cols]
        header.append("end_header\n")
        body = np.column_stack(list(cols.values())).astype("<f8") if len(contacts) else np.empty(0, "<f8")
        with open(tmp, "wb") as f:
            f.write("\n".join(header).encode("ascii"))
            f.write(body.tobytes())


def clean_contacts(contacts: Contacts, where: str, merge_tol: float = 1e-9) -> Contacts:
    """Check contacts for reconstruction: finite, >= 2, non-zero normals; normalise; merge duplicates.

    Duplicates (same position within merge_tol) are merged by averaging their normals, since two
    identical positions make the covariance singular.
    """
    n = len(contacts)
    if n == 0:
        raise InputError(f"{where}: no contacts")
    bad = ~np.isfinite(contacts.points).all(1) | ~np.isfinite(contacts.normals).all(1)
    if bad.any():
        raise InputError(f"{where}: NaN or infinite value in contact(s) {_rows(np.flatnonzero(bad))}")
    lengths = np.linalg.norm(contacts.normals, axis=1)
    zero = lengths < 1e-9
    if zero.any():
        raise InputError(f"{where}: zero-length normal in contact(s) {_rows(np.flatnonzero(zero))}")
    if np.abs(lengths - 1).max() > 1e-3:
        log.info("%s: normals of lengths %.3g..%.3g normalised", where, lengths.min(), lengths.max())
    out = Contacts(
        contacts.points, contacts.normals / lengths[:, None], contacts.t, contacts.confidence, contacts.extra
    )
    keys = np.round(out.points / max(merge_tol, 1e-15)).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    if len(first) < n:
        inverse = inverse.ravel()
        summed = np.zeros((len(first), 3))
        np.add.at(summed, inverse, out.normals)
        norms = np.linalg.norm(summed, axis=1)
        if (norms < 1e-9).any():
            raise InputError(f"{where}: duplicate contacts with opposite normals cannot be merged")
        groups = np.argsort(first)  # keep the file's order: each group where it first appears
        merged = out.subset(first[groups])
        merged.normals = (summed / norms[:, None])[groups]
        log.info("%s: merged %d duplicate contact(s)", where, n - len(first))
        out = merged
    if len(out) < 2:
        raise InputError(f"{where}: need at least 2 distinct contacts, got {len(out)}")
    return out


def _rows(idx: np.ndarray) -> str:
    shown = ", ".join(str(i + 1) for i in idx[:5])
    return shown + (f" and {len(idx) - 5} more" if len(idx) > 5 else "")
