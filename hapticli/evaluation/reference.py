"""The shape a reconstruction is scored against: a mesh file, or the reference a session carries.

A simulated session holds its object's true mesh (the `reference.stl` attachment) in the arm's base frame,
whose z = 0 is the table top (the arm files' convention): so a session also says what the object stands on
(SESSION_TABLE, which no touch can reach) and, for a planar arm, the plane its profile lies in. A mesh file
says neither; its caller names them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.evaluation.support import AxisPlane, SupportPlane
from hapticli.io.meshes import load_mesh, mesh_from_bytes
from hapticli.meshing.surface import HalfSpace

if TYPE_CHECKING:
    from hapticli.session.reader import Session

SESSION_TABLE = HalfSpace(np.array([0.0, 0.0, 1.0]), 0.0)  # the arm files' base frame: z up from the table
SUPPORT_BAND = 1e-3  # m above the support plane that also counts as untouchable (the pad's rim, the mesh)


@dataclass(frozen=True)
class Reference:
    """The reference mesh; for a session also its table and (planar arms) the arm's plane."""

    mesh: trimesh.Trimesh
    table: HalfSpace | None = None
    arm_plane: AxisPlane | None = None

    def support(self, band: float = SUPPORT_BAND) -> SupportPlane | None:
        """The session's table as the support plane (None for a mesh file)."""
        return None if self.table is None else SupportPlane(self.table, band)


def arm_plane(arm: ArmConfig) -> AxisPlane | None:
    """The plane a planar arm works in (through its base), if it is axis-aligned; None for a spatial arm."""
    normal = arm.plane_normal
    if normal is None or not np.isclose(np.max(np.abs(normal)), 1.0):
        return None
    return AxisPlane.from_half_space(HalfSpace(normal, 0.0))


def _from_session(stl: bytes | None, metadata: dict[str, dict[str, str]], name: str) -> Reference:
    from hapticli.session.reader import metadata_arm

    if stl is None:
        raise InputError(
            f"{name}: the recording has no reference.stl attachment (hapticli's simulated sessions carry one, "
            "ROS bags cannot): pass the reference mesh file"
        )
    arm = metadata_arm(metadata, name)
    plane = None if arm is None else arm_plane(arm)
    return Reference(mesh_from_bytes(stl, "stl", f"{name} (reference.stl)"), SESSION_TABLE, plane)


def session_reference(session: Session) -> Reference:
    """The reference of a loaded session."""
    return _from_session(session.reference_mesh, session.metadata, str(session.path))


def load_reference(path: str | os.PathLike[str]) -> Reference:
    """A reference mesh file, or the reference of a recording (read without decoding its messages)."""
    from hapticli.session.recording import is_recording_path

    path = Path(path)
    if not is_recording_path(path):
        return Reference(load_mesh(path))
    from hapticli.session.reader import read_metadata, read_reference_mesh

    return _from_session(read_reference_mesh(path), read_metadata(path), str(path))
