"""Writing meshes: binary STL, or PLY (with per-vertex properties such as the GPIS variance)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.io.atomic import atomic_output
from hapticli.io.outputs import MESH_SUFFIXES


def check_mesh_path(path: str | Path) -> str:
    """The output format from the file name; fail before any work is done if it is unknown."""
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{path}: unknown mesh format '{suffix}' (use {', '.join(MESH_SUFFIXES)})")
    return suffix[1:]


def save_mesh(path: str | Path, mesh: trimesh.Trimesh, vertex_properties: dict[str, np.ndarray] | None = None) -> None:
    fmt = check_mesh_path(path)
    mesh = mesh.copy()
    for name, values in (vertex_properties or {}).items():
        mesh.vertex_attributes[name] = np.asarray(values, dtype=float)
    with atomic_output(path) as tmp:
        mesh.export(tmp, file_type=fmt)
