"""`hapticli reconstruct` end to end: CliRunner and a real subprocess, good and bad input."""

import subprocess
import sys

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.io.contacts import Contacts, write_contacts


def _sphere_file(path, n=30, radius=0.05):
    rng = np.random.default_rng(5)
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    write_contacts(path, Contacts(radius * p, p))
    return path


def _planar_file(path):
    a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    p = np.column_stack([0.04 * np.cos(a), np.zeros_like(a), 0.04 * np.sin(a)])
    write_contacts(path, Contacts(p, p / 0.04))
    return path


def test_reconstruct_stl_and_ply_with_variance(tmp_path):
    src = _sphere_file(tmp_path / "c.ply")
    r = CliRunner().invoke(cli, ["reconstruct", str(src), "-o", str(tmp_path / "m.stl"), "--resolution", "40"])
    assert r.exit_code == 0, r.output
    mesh = trimesh.load(tmp_path / "m.stl")
    assert mesh.is_watertight and mesh.volume == pytest.approx(4 / 3 * np.pi * 0.05**3, rel=0.05)
    r = CliRunner().invoke(
        cli, ["reconstruct", str(src), "-o", str(tmp_path / "m.ply"), "--variance", "--resolution", "32"]
    )
    assert r.exit_code == 0, r.output
    assert b"property double variance" in (tmp_path / "m.ply").read_bytes()[:600]


def test_reconstruct_planar_with_contour_picture(tmp_path):
    src = _planar_file(tmp_path / "p.csv")
    out, png = tmp_path / "m.stl", tmp_path / "c.png"
    r = CliRunner().invoke(cli, ["reconstruct", str(src), "-o", str(out), "--contour", str(png), "--depth", "0.02"])
    assert r.exit_code == 0, r.output
    mesh = trimesh.load(out)
    assert mesh.is_watertight
    assert mesh.extents[1] == pytest.approx(0.02)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_normals_baseline_and_interior_option(tmp_path):
    src = _sphere_file(tmp_path / "c.ply", n=60)
    r = CliRunner().invoke(
        cli,
        [
            "reconstruct",
            str(src),
            "-o",
            str(tmp_path / "m.stl"),
            "--no-normals",
            "--interior",
            "0,0,0",
            "--resolution",
            "40",
        ],
    )
    assert r.exit_code == 0, r.output
    assert trimesh.load(tmp_path / "m.stl").is_watertight


@pytest.mark.parametrize(
    ("content", "args", "message"),
    [
        ("", [], "empty file"),
        ("x,y,z,nx,ny,nz\n0,0,0,0,0,1\n", [], "at least 2"),
        ("x,y,z,nx,ny,nz\n0,0,nan,0,0,1\n1,0,0,1,0,0\n", [], "NaN"),
        ("x,y,z,nx,ny,nz\n0,0,0,0,0,0\n1,0,0,1,0,0\n", [], "zero-length"),
        ("u,v,w\n1,2,3\n", [], "header"),
        (None, ["--margin", "-1"], "--margin"),
        (None, ["--resolution", "2"], "--resolution"),
        (None, ["--support-plane", "q=3"], "plane"),
        (None, ["--variance"], "ply"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, content, args, message):
    src = tmp_path / "in.csv"
    if content is None:
        _sphere_file(src)
    else:
        src.write_text(content)
    out = tmp_path / "m.stl"
    r = CliRunner().invoke(cli, ["reconstruct", str(src), "-o", str(out), *args])
    assert r.exit_code == 2, r.output
    assert message in r.output and "Traceback" not in r.output
    assert not out.exists() and not list(tmp_path.glob(".*part"))


def test_subprocess_error_and_success(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    p = subprocess.run(
        [sys.executable, "-m", "hapticli", "reconstruct", str(bad), "-o", str(tmp_path / "m.stl")],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and p.stderr.startswith("error:")
    src = _sphere_file(tmp_path / "c.ply")
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "hapticli",
            "reconstruct",
            str(src),
            "-o",
            str(tmp_path / "m.stl"),
            "--resolution",
            "32",
        ],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    assert "m.stl" in p.stdout and "reconstructing" in p.stderr


def test_version_and_help():
    r = CliRunner().invoke(cli, ["--version"])
    assert r.exit_code == 0 and "hapticli" in r.output
    for command in cli.commands:
        assert CliRunner().invoke(cli, [command, "--help"]).exit_code == 0
