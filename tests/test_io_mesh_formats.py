"""Meshes out as STL, PLY, OBJ and GLB (issue 15): each read back holds the same surface, in metres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.io.mesh_writer import save_mesh
from hapticli.io.meshes import load_mesh


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".obj", ".glb"])
def test_each_format_round_trips(tmp_path: Path, suffix: str) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    mesh.apply_translation([0.25, 0.0, 0.05])  # base-frame metres, z up: GLB must not turn it y-up
    path = tmp_path / f"m{suffix}"
    save_mesh(path, mesh)
    back = load_mesh(path)
    assert back.is_watertight and len(back.faces) == len(mesh.faces)
    np.testing.assert_allclose(back.bounds, mesh.bounds, atol=1e-6)  # GLB stores float32
    assert back.volume == pytest.approx(mesh.volume, rel=1e-5)


def test_vertex_properties_need_ply(tmp_path: Path) -> None:
    mesh = trimesh.creation.box()
    with pytest.raises(InputError, match=r"need a \.ply file"):
        save_mesh(tmp_path / "m.obj", mesh, {"variance": np.zeros(len(mesh.vertices))})
    with pytest.raises(InputError, match=r"unknown mesh format '\.off'"):
        save_mesh(tmp_path / "m.off", mesh)


def test_reconstruct_help_gives_formats_and_unit() -> None:
    text = " ".join(CliRunner().invoke(cli, ["reconstruct", "--help"]).output.split())
    assert ".obj or .glb" in text and "metres" in text
