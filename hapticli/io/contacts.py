"""Oriented contacts on disk: PLY (x y z nx ny nz t confidence) and CSV with a header.

PLY is what MeshLab, CloudCompare and Open3D read; CSV is for shell pipelines. Readers accept ASCII and
binary PLY with the vertex element anywhere among others and any extra vertex properties (kept in `extra`,
ignored by reconstruction), and CSV whose header names at least x,y,z,nx,ny,nz; normals may also be named
normal_x, normal_y, normal_z (PCL, Open3D). They refuse what does not add up (hapticli.io.ply's rules, a
column named twice, a row of the wrong length, a value that is not finite, a confidence outside 0..1) and,
in files hapticli wrote, any byte changed or cut (hapticli.io.checksum). Units are metres, the frame is
the robot's base frame.
"""

from __future__ import annotations

import csv
import logging
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hapticli.errors import InputError
from hapticli.io import ply
from hapticli.io.atomic import atomic_output
from hapticli.io.checksum import comment_lines, sealed, verify
from hapticli.io.outputs import CONTACT_SUFFIXES

log = logging.getLogger(__name__)

REQUIRED = ("x", "y", "z", "nx", "ny", "nz")
OPTIONAL = ("t", "confidence")
ALIASES = {"normal_x": "nx", "normal_y": "ny", "normal_z": "nz"}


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


def _canonical(names: list[str], where: str) -> list[str]:
    """Column names with the normals' aliases replaced; a column named twice (either way) is an error."""
    out = [ALIASES.get(n, n) for n in names]
    for i, name in enumerate(out):
        if name in out[:i]:
            first = names[out.index(name)]
            raise InputError(f"{where}: column {name} given twice ({first!r} and {names[i]!r})")
    return out


def _from_columns(columns: dict[str, np.ndarray], where: str) -> Contacts:
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise InputError(
            f"{where}: missing column(s) {','.join(missing)} (found {','.join(columns) or 'none'}; "
            f"need {','.join(REQUIRED)}; normals may be named normal_x,normal_y,normal_z)"
        )
    for name in REQUIRED + OPTIONAL:
        if name in columns and not np.isfinite(columns[name]).all():
            rows = np.flatnonzero(~np.isfinite(columns[name]))
            raise InputError(f"{where}: {name} is NaN or infinite in contact(s) {_rows(rows)}")
    if "confidence" in columns and ((columns["confidence"] < 0) | (columns["confidence"] > 1)).any():
        rows = np.flatnonzero((columns["confidence"] < 0) | (columns["confidence"] > 1))
        raise InputError(f"{where}: confidence outside 0..1 in contact(s) {_rows(rows)}")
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
    header = ply.parse_header(data, where)
    verify(data, header.comments, where)
    vertex = next((e for e in header.elements if e.name == "vertex"), None)
    if vertex is None:
        found = ", ".join(e.name for e in header.elements) or "none"
        raise InputError(f"{where}: PLY has no vertex element (elements: {found})")
    if not vertex.scalar:
        raise InputError(f"{where}: PLY vertex element has list properties; expected scalar x y z nx ny nz")
    columns = ply.read_elements(data, header, where)["vertex"]
    names = _canonical(list(columns), where)
    return _from_columns(dict(zip(names, columns.values(), strict=True)), where)


def _read_csv(data: bytes, where: str) -> Contacts:
    verify(data, comment_lines(data, b"#"), where)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a PLY or CSV contacts file") from None
    if not text.endswith("\n"):
        raise InputError(f"{where}: the last line has no newline (truncated?)")
    numbered = [(i, line) for i, line in enumerate(text.splitlines(), 1) if line.strip() and line[0] != "#"]
    if not numbered:
        raise InputError(f"{where}: no header line (only comments)")
    try:  # line by line: a quote must not join lines into one field
        rows = [next(csv.reader([line], strict=True)) for _, line in numbered]
    except csv.Error as exc:
        raise InputError(f"{where}: bad CSV line ({exc})") from None
    header = [h.strip().lower() for h in rows[0]]
    if not any(ALIASES.get(h, h) in REQUIRED for h in header):
        raise InputError(f"{where}: CSV needs a header naming {','.join(REQUIRED)}, got '{','.join(rows[0])}'")
    header = _canonical(header, where)
    values = np.empty((len(rows) - 1, len(header)))
    for k, ((number, _), row) in enumerate(zip(numbered[1:], rows[1:], strict=True)):
        if len(row) != len(header):
            raise InputError(f"{where}: line {number} has {len(row)} values, the header names {len(header)} columns")
        try:
            values[k] = [float(v) for v in row]
        except ValueError as exc:
            raise InputError(f"{where}: bad CSV row at line {number}: {exc}") from None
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
    return _read_csv(data, where)


def _columns(contacts: Contacts) -> dict[str, np.ndarray]:
    cols = {name: contacts.points[:, i] for i, name in enumerate(REQUIRED[:3])}
    cols.update({name: contacts.normals[:, i] for i, name in enumerate(REQUIRED[3:])})
    if contacts.t is not None:
        cols["t"] = contacts.t
    if contacts.confidence is not None:
        cols["confidence"] = contacts.confidence
    return cols


def contacts_csv(contacts: Contacts) -> bytes:
    """The CSV file's bytes: a checksum line, the header, a row per contact."""
    cols = _columns(contacts)
    rows = np.column_stack(list(cols.values())) if len(contacts) else []
    lines = [",".join(cols)] + [",".join(f"{v:.9g}" for v in row) for row in rows]
    return sealed("#", b"", ("\n".join(lines) + "\n").encode())


def contacts_ply(contacts: Contacts) -> bytes:
    """The binary little-endian PLY file's bytes (doubles), with a checksum line in its header."""
    cols = _columns(contacts)
    header = ["comment hapticli oriented contacts (metres)", f"element vertex {len(contacts)}"]
    header += [f"property double {name}" for name in cols]
    header.append("end_header\n")
    body = np.column_stack(list(cols.values())).astype("<f8") if len(contacts) else np.empty(0, "<f8")
    return sealed("comment", b"ply\nformat binary_little_endian 1.0\n", "\n".join(header).encode() + body.tobytes())


def write_contacts(path: str | Path, contacts: Contacts) -> None:
    """Binary little-endian PLY for .ply, CSV for .csv, CSV on stdout for '-'."""
    if str(path) == "-":
        sys.stdout.flush()
        sys.stdout.buffer.write(contacts_csv(contacts))
        sys.stdout.buffer.flush()
        return
    suffix = Path(path).suffix.lower()
    if suffix not in CONTACT_SUFFIXES:
        raise InputError(f"{path}: contacts are written as {' or '.join(CONTACT_SUFFIXES)}, not {suffix or '...'}")
    data = contacts_csv(contacts) if suffix == ".csv" else contacts_ply(contacts)
    with atomic_output(path) as tmp:
        tmp.write_bytes(data)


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
