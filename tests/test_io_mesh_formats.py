"""Meshes out as STL, PLY, OBJ and GLB (issue 15): each read back holds the same surface, in metres."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.io.mesh_writer import save_mesh
from hapticli.io.meshes import load_mesh, read_fit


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


FIT = {
    "hyper": {"kernel": "thin-plate", "margin": 1.5, "length_scale": None, "value_noise": 0.0012, "normal_noise": 0.05},
    "learned": None,
    "outliers": 2,
}


def test_a_ply_keeps_what_the_model_was_fitted_with(tmp_path: Path) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    path = tmp_path / "m.ply"
    save_mesh(path, mesh, {"variance": np.arange(len(mesh.vertices), dtype=float)}, fit=FIT)
    assert read_fit(path) == FIT
    back = load_mesh(path)  # the comment leaves the surface and its properties as they were
    assert len(back.faces) == len(mesh.faces) and back.is_watertight
    # evaluate reports it: in its table (here the mesh against itself) and in its JSON
    table = CliRunner().invoke(cli, ["evaluate", str(path), str(path), "--samples", "500"])
    assert table.exit_code == 0 and "value noise 0.0012 m, normal noise 0.05 (fixed); 2 outlying" in table.stdout
    scores = CliRunner().invoke(cli, ["evaluate", str(path), str(path), "--samples", "500", "--json"])
    assert json.loads(scores.stdout)["fit"] == FIT
    ply, format_line, rest = trimesh.exchange.ply.export_ply(mesh, encoding="ascii").decode().split("\n", 2)
    path.write_text(f"{ply}\n{format_line}\ncomment made by hand\ncomment hapticli-fit {json.dumps(FIT)}\n{rest}")
    assert read_fit(path) == FIT  # an ASCII PLY, the comment among others
    save_mesh(tmp_path / "m.stl", mesh, fit=FIT)  # STL has no place for it: the mesh is written alone
    assert read_fit(tmp_path / "m.stl") is None and len(load_mesh(tmp_path / "m.stl").faces) == len(mesh.faces)
    save_mesh(path, mesh)
    assert read_fit(path) is None


def test_a_fit_comment_longer_than_a_read_block_is_found_whole(tmp_path: Path) -> None:
    # read_fit reads the header alone, block by block: a comment across blocks must come back whole
    fit = FIT | {"learned": {"contacts": 15, "note": "x" * 9000}}
    path = tmp_path / "m.ply"
    save_mesh(path, trimesh.creation.icosphere(subdivisions=3), fit=fit)
    assert read_fit(path) == fit


@pytest.mark.parametrize(
    "broken",
    [
        '{"outliers":2',  # cut short
        '{"outliers":2}',  # keys missing
        json.dumps(FIT | {"outliers": "2"}),
        json.dumps(FIT | {"learned": [15]}),
        json.dumps(FIT | {"hyper": FIT["hyper"] | {"value_noise": None}}),
    ],
)
def test_a_broken_fit_comment_is_not_taken(tmp_path: Path, caplog: pytest.LogCaptureFixture, broken: str) -> None:
    path = tmp_path / "m.ply"
    save_mesh(path, trimesh.creation.box(), fit=FIT)
    data = path.read_bytes()
    path.write_bytes(data.replace(json.dumps(FIT, separators=(",", ":")).encode(), broken.encode(), 1))
    assert read_fit(path) is None and "not what hapticli writes there" in caplog.text
    assert len(load_mesh(path).faces) == 12
