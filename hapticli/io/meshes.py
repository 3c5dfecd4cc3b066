"""Reading triangle meshes (STL, PLY, OBJ, ...) into one trimesh.Trimesh, with one-line errors."""

from __future__ import annotations

import io
import json
import logging
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from hapticli.errors import InputError
from hapticli.io import ply

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".stl", ".ply", ".obj", ".off", ".glb", ".gltf")
FIT_COMMENT = "hapticli-fit"  # a PLY header comment: this word, then what the model was fitted with (JSON)


def load_mesh(path: str | os.PathLike[str]) -> trimesh.Trimesh:
    """Load the triangles of a mesh file; scenes are flattened into one mesh in their world frame."""
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputError(f"{source}: not a mesh file (expected one of {', '.join(MESH_SUFFIXES)})")
    try:
        data = source.read_bytes()
    except OSError as exc:
        raise InputError(f"{source}: cannot read ({exc.strerror or exc})") from exc
    return mesh_from_bytes(data, suffix[1:], str(source))


def read_fit(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """What the reconstruction in a PLY was fitted with (mesh_writer.save_mesh's `fit`), None where the
    file does not say (another format, another writer); a comment that is not valid JSON is not taken."""
    source = Path(path)
    if source.suffix.lower() != ".ply":
        return None
    try:
        data = _ply_header_bytes(source)
    except OSError as exc:
        raise InputError(f"{source}: cannot read ({exc.strerror or exc})") from exc
    for _, text in ply.parse_header(data, str(source)).comments:
        word, _, value = text.partition(" ")
        if word != FIT_COMMENT:
            continue
        try:
            fit = json.loads(value)
        except json.JSONDecodeError:
            fit = None
        if _is_fit(fit):
            return fit
        log.warning("%s: its %s comment is not what hapticli writes there: ignored", source, FIT_COMMENT)
        return None
    return None


def _ply_header_bytes(source: Path, block: int = 4096) -> bytes:
    """The file's bytes up to the line after its end_header (all of them if it has none): its caller has
    read the mesh already, and the body can be large."""
    data = b""
    with source.open("rb") as f:
        while chunk := f.read(block):
            data += chunk
            end = data.find(b"\n" + ply.END_HEADER)  # the keyword at a line's start, not inside a comment
            newline = data.find(b"\n", end + 1) if end >= 0 else -1
            if newline >= 0:
                return data[: newline + 1]
    return data


def _is_fit(fit: Any) -> bool:
    """Whether `fit` has Reconstruction.fit_record()'s shape (a hand-edited comment may not)."""
    if not isinstance(fit, dict) or set(fit) != {"hyper", "learned", "outliers"}:
        return False
    hyper, learned = fit["hyper"], fit["learned"]
    if not isinstance(hyper, dict) or not isinstance(hyper.get("kernel"), str):
        return False
    if not all(isinstance(hyper.get(k), int | float) for k in ("margin", "value_noise", "normal_noise")):
        return False
    if learned is not None and not (isinstance(learned, dict) and isinstance(learned.get("contacts"), int)):
        return False
    return isinstance(fit["outliers"], int)


def mesh_from_bytes(data: bytes, file_type: str, name: str) -> trimesh.Trimesh:
    """Parse mesh bytes (e.g. a session's reference.stl attachment); `name` is what errors call the source."""
    if file_type == "stl":
        _check_stl(data, name)
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=file_type, process=True)
    except Exception as exc:  # trimesh's parsers raise anything from ValueError to struct.error
        raise InputError(f"{name}: unreadable {file_type.upper()} mesh ({type(exc).__name__}: {exc})") from exc
    if isinstance(loaded, trimesh.Scene):
        geometries = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geometries) if geometries else trimesh.Trimesh()
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{name}: holds a {type(loaded).__name__}, not a triangle mesh")
    if len(loaded.faces) == 0:
        raise InputError(f"{name}: the mesh is empty (no triangles)")
    if not np.all(np.isfinite(loaded.vertices)):
        raise InputError(f"{name}: the mesh has non-finite vertex coordinates")
    if loaded.area <= 0.0:
        raise InputError(f"{name}: the mesh has zero surface area (all triangles degenerate)")
    return loaded


def _check_stl(data: bytes, name: str) -> None:
    """Binary STL (80-byte header, triangle count, 50 bytes per triangle) or ASCII text: trimesh takes
    anything of the wrong size for ASCII and guesses its encoding, so garbage is refused here first."""
    count = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else None
    if count is not None and len(data) == 84 + 50 * count:
        return
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        size = f"{len(data)} bytes is not a binary STL's size" + ("" if count is None else f" for {count} triangles")
        raise InputError(f"{name}: not an STL file ({size}, and not ASCII text)") from None
    if not text.lstrip().lower().startswith("solid"):
        raise InputError(f"{name}: not an STL file (not a binary STL's size, and ASCII STL starts with 'solid')")
