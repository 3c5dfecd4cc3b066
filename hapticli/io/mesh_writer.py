"""Writing meshes: binary STL, PLY (with per-vertex properties such as the GPIS variance), OBJ or GLB, in
the coordinates given (hapticli's: metres, the robot's base frame, z up; glTF viewers assume y up, and a
GLB keeps hapticli's z-up coordinates so that every format holds the same numbers)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output
from hapticli.io.meshes import FIT_COMMENT
from hapticli.io.outputs import MESH_SUFFIXES


def check_mesh_path(path: str | Path) -> str:
    """The output format from the file name; fail before any work is done if it is unknown."""
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: unknown mesh format '{suffix}' (use {', '.join(MESH_SUFFIXES)})")
    return suffix[1:]


def save_mesh(
    path: str | Path,
    mesh: trimesh.Trimesh,
    vertex_properties: dict[str, np.ndarray] | None = None,
    fit: dict[str, Any] | None = None,
) -> None:
    """Write `mesh` atomically; `fit` (what a reconstruction was fitted with, plain data) goes into a PLY
    header's comment, where `read_fit` finds it: the other formats have no place for it."""
    fmt = check_mesh_path(path)
    mesh = mesh.copy()
    if vertex_properties and fmt != "ply":
        raise InputError(f"{path}: per-vertex properties ({', '.join(vertex_properties)}) need a .ply file")
    for name, values in (vertex_properties or {}).items():
        mesh.vertex_attributes[name] = np.asarray(values, dtype=float)
    data = mesh.export(file_type=fmt)
    if fit is not None and fmt == "ply":
        data = _with_comment(data, f"{FIT_COMMENT} {json.dumps(fit, separators=(',', ':'))}")
    with atomic_output(path) as tmp:
        Path(tmp).write_bytes(data if isinstance(data, bytes) else data.encode())


def _with_comment(ply: bytes, text: str) -> bytes:
    """The PLY with a comment line (`text`, one line: JSON escapes its newlines) after its format line; the
    header is ASCII whatever the encoding."""
    first = ply.index(b"\n", ply.index(b"\n") + 1) + 1
    return ply[:first] + f"comment {text}\n".encode() + ply[first:]
