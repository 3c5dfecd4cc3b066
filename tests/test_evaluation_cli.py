"""`hapticli evaluate` through click's CliRunner: table, JSON, figure, error mesh, and bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.config.arm import load_arm
from hapticli.config.values import parse_fraction, parse_length
from hapticli.errors import InputError
from hapticli.evaluation.evaluate import evaluate_meshes
from hapticli.evaluation.reference import arm_plane, load_reference, session_reference
from hapticli.evaluation.result import EvaluationSettings
from hapticli.session.reader import load_session

R_REC, R_REF = 0.050, 0.053
FAST = ["--samples", "5000", "--seed", "4"]


@pytest.fixture(scope="module")
def meshes(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A reconstruction and a reference in metres: spheres 3 mm apart, standing on z = 0."""
    root = tmp_path_factory.mktemp("meshes")
    rec, ref = trimesh.creation.icosphere(3, radius=R_REC), trimesh.creation.icosphere(3, radius=R_REF)
    rec.apply_translation((0, 0, R_REF))
    ref.apply_translation((0, 0, R_REF))
    rec.export(root / "rec.stl")
    ref.export(root / "ref.ply")
    return root / "rec.stl", root / "ref.ply"


def run(*args: object) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, ["evaluate", *map(str, args)])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.stdout, result.stderr


def read_ply_vertices(path: Path) -> np.ndarray:
    """The vertex table of a binary little-endian PLY, parsed here from its header (not via trimesh)."""
    raw = path.read_bytes()
    header, body = raw.split(b"end_header\n", 1)
    types = {"float": "<f4", "double": "<f8", "uchar": "u1", "int": "<i4"}
    fields, count, in_vertex = [], 0, False
    for line in header.decode().splitlines():
        words = line.split()
        if words[:2] == ["element", "vertex"]:
            count, in_vertex = int(words[2]), True
        elif words[:1] == ["element"]:
            in_vertex = False
        elif words[:1] == ["property"] and in_vertex:
            fields.append((words[2], types[words[1]]))
    assert "binary_little_endian" in header.decode()
    return np.frombuffer(body, dtype=np.dtype(fields), count=count)


def test_table_names_conventions_and_matches_the_library(meshes: tuple[Path, Path]) -> None:
    rec, ref = meshes
    code, out, _ = run(rec, ref, *FAST, "--tau", "4mm")
    assert code == 0
    expected = evaluate_meshes(
        trimesh.load(rec), trimesh.load(ref), EvaluationSettings(samples=5000, seed=4, tau=0.004)
    )
    rows = dict(re.findall(r"^(\S.*?)\s{2,}(\S+)\s{2,}", out, flags=re.MULTILINE))
    assert float(rows["Chamfer-L1"]) == pytest.approx(expected.surface.chamfer_l1, rel=1e-5)
    assert float(rows["volumetric IoU"]) == pytest.approx(expected.volume.iou, abs=1e-4)
    assert "Occupancy Networks" in out and "sample-based" in out and "manifold3d" in out
    assert "F-score (absolute)" in out and "tau = 0.004" in out


def test_json_has_every_metric_and_its_parameters(meshes: tuple[Path, Path]) -> None:
    rec, ref = meshes
    code, out, _ = run(
        rec,
        ref,
        *FAST,
        "--tau",
        "1cm",
        "--tau-relative",
        "2%",
        "--support-plane",
        "z=0",
        "--plane",
        "y=0",
        "--json",
    )
    assert code == 0
    data = json.loads(out)
    assert data["settings"]["tau"] == pytest.approx(0.01)
    assert data["settings"]["tau_relative"] == pytest.approx(0.02)
    assert data["settings"]["support"]["plane"] == "z=0 (band 0.001)"
    assert data["settings"]["support"]["normal"] == [0.0, 0.0, 1.0]
    assert data["fscore_relative"]["tau"] == pytest.approx(0.02 * 2 * R_REF, rel=1e-3)
    # 3 mm apart (2.8 mm at the facets): every sample within 1 cm (lateral excess beyond 7 mm has
    # probability exp(-pi rho (7 mm)^2) ~ e^-20 at this density), none within 2.1 mm.
    assert data["fscore_absolute"]["fscore"] == 1.0 and data["fscore_relative"]["fscore"] == 0.0
    assert data["profile"]["plane"] == "y=0"
    assert data["reference_samples_kept"] < data["reference_samples"] == 5000
    # STL/PLY store float32 vertices: the solids are similar only to ~1e-7 relative.
    assert data["volume"]["iou"] == pytest.approx((R_REC / R_REF) ** 3, rel=1e-6)
    assert set(data["conventions"]) >= {
        "chamfer_l1",
        "chamfer_l2",
        "fscore",
        "normal_consistency",
        "hausdorff",
        "iou",
        "support_plane",
        "profile",
    }
    assert data["warnings"] == []


def test_plot_writes_a_png(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    rec, ref = meshes
    figure = tmp_path / "fig" / "overlay.png"
    code, _, err = run(rec, ref, *FAST, "--plane", "y=0", "--support-plane", "z=0", "--plot", figure)
    assert code == 0 and "overlay figure" in err
    import matplotlib.image

    image = matplotlib.image.imread(figure)
    assert image.ndim == 3 and image.shape[1] > 2 * image.shape[0]  # four panels side by side
    assert np.unique(image.reshape(-1, image.shape[2]), axis=0).shape[0] > 10  # not blank


def test_error_mesh_has_distances_and_colours(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    rec, _ = meshes
    centre = np.array([0.01, 0.0, R_REF])  # reference off-centre by 1 cm: distances vary over the mesh
    reference = trimesh.creation.icosphere(3, radius=R_REF)
    reference.apply_translation(centre)
    reference.export(tmp_path / "ref.stl")
    out = tmp_path / "error.ply"
    code, _, err = run(rec, tmp_path / "ref.stl", *FAST, "--error-mesh", out)
    assert code == 0 and "vertex property 'distance'" in err
    vertices = read_ply_vertices(out)
    assert len(vertices) == len(trimesh.load(rec).vertices)
    plane_radius = np.min(np.einsum("ij,ij->i", reference.face_normals, reference.triangles[:, 0] - centre))
    # The reference surface lies in the shell [plane_radius, R_REF] around its centre.
    radius = np.linalg.norm(np.column_stack([vertices[c] for c in "xyz"]) - centre, axis=1)
    low = np.maximum.reduce([plane_radius - radius, radius - R_REF, np.zeros_like(radius)])
    high = np.maximum(np.abs(radius - R_REF), np.abs(radius - plane_radius))
    assert np.all(vertices["distance"] >= low - 1e-6) and np.all(vertices["distance"] <= high + 1e-6)
    colours = np.column_stack([vertices[c] for c in ("red", "green", "blue")]).astype(int)
    near, far = np.argmin(vertices["distance"]), np.argmax(vertices["distance"])
    assert np.abs(colours[near] - colours[far]).sum() > 200  # viridis: dark violet vs yellow


def test_reference_transform_from_numbers_and_npy(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    rec, ref = meshes
    moved = trimesh.load(ref)
    moved.apply_translation((1.0, 0, 0))
    moved.export(tmp_path / "moved.stl")
    transform = np.eye(4)
    transform[0, 3] = -1.0
    np.save(tmp_path / "t.npy", transform)
    np.savetxt(tmp_path / "t.txt", transform)
    numbers = ",".join(f"{v:g}" for v in transform.ravel())
    direct = json.loads(run(rec, ref, *FAST, "--json")[1])
    for spec in (numbers, tmp_path / "t.npy", tmp_path / "t.txt"):
        code, out, _ = run(rec, tmp_path / "moved.stl", *FAST, "--json", "--reference-transform", spec)
        assert code == 0
        assert json.loads(out)["surface"]["chamfer_l1"] == pytest.approx(direct["surface"]["chamfer_l1"], rel=1e-6)


def test_option_parsers() -> None:
    assert parse_length("2mm", "t") == pytest.approx(0.002)
    assert parse_length("0.002", "t") == pytest.approx(0.002)
    assert parse_length("1cm", "t") == pytest.approx(0.01)
    assert parse_length(" 5 um ", "t") == pytest.approx(5e-6)
    assert parse_fraction("1%", "f") == pytest.approx(0.01) and parse_fraction("0.05", "f") == 0.05
    for bad in ("2 inches", "mm", ""):
        with pytest.raises(InputError, match="not a length"):
            parse_length(bad, "--tau")
    with pytest.raises(InputError, match=r"\(0, 100%\]"):
        parse_fraction("150%", "--tau-relative")


def test_warnings_for_open_meshes_and_unit_mixups(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    rec, ref = meshes
    sphere = trimesh.load(rec)
    trimesh.Trimesh(sphere.vertices, sphere.faces[10:]).export(tmp_path / "open.stl")
    code, out, err = run(tmp_path / "open.stl", ref, *FAST)
    assert code == 0 and "not watertight" in err and "n/a" in out
    millimetres = trimesh.load(ref)
    millimetres.apply_scale(1000.0)
    millimetres.export(tmp_path / "mm.stl")
    code, out, err = run(rec, tmp_path / "mm.stl", *FAST, "--tau", "2mm")
    assert code == 0 and "scales differ" in err and "read as metres" in err


def error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_bad_inputs_give_one_line_errors(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    rec, ref = meshes
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "garbage.stl").write_bytes(b"solid x\nthis is not an stl\n")
    (tmp_path / "points.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        b"end_header\n0 0 0\n1 1 1\n"
    )
    (tmp_path / "mesh.xyz").write_text("0 0 0\n")
    cases = [
        ((tmp_path / "missing.stl", ref), "cannot read"),
        ((tmp_path / "empty.stl", ref), "empty"),
        ((tmp_path / "garbage.stl", ref), "empty"),
        ((rec, tmp_path / "points.ply"), "not a triangle mesh|empty"),
        ((tmp_path / "mesh.xyz", ref), "not a mesh file"),
        ((rec, ref, "--tau", "two"), "not a length"),
        ((rec, ref, "--tau", "0"), r"Invalid value for '--tau': 0.0 is not in the range x>0"),
        ((rec, ref, "--plane", "1,1,0,0"), "must be axis-aligned"),
        ((rec, ref, "--error-mesh", tmp_path / "err.stl"), r"\(use \.ply\)"),
        ((rec, ref, "--plot", tmp_path / "fig.jpeg"), r"\(use \.png, \.svg, \.pdf\)"),
        ((rec, ref, "--reference-transform", "1,2,3"), "expected 16 numbers"),
        ((rec, ref, "--reference-transform", ",".join(["0"] * 15 + ["1"])), "singular"),
        ((rec, ref, "--plane", "y=1"), "does not cut the reference"),
        ((rec, ref, "--support-plane", "z=1"), "support band"),
    ]
    for args, message in cases:
        code, out, err = run(*args, *FAST)
        assert code == 2, (args, err)
        assert re.search(message, error_line(err)), (args, err)
        assert out == ""
    # click's own usage errors (a malformed option value) are one `error:` line too, exit 2.
    code, out, err = run(rec, ref, "--support-plane", "q=1", "--plot", tmp_path / "fig.png")
    assert code == 2 and "Invalid value for '--support-plane'" in error_line(err)
    assert not (tmp_path / "fig.png").exists()


def test_session_reference(meshes: tuple[Path, Path], tmp_path: Path) -> None:
    import hapticli.arms
    from hapticli.session.writer import SessionWriter

    rec, ref = meshes
    stl = trimesh.load(ref).export(file_type="stl")
    arm = {"name": "planar4", "toml": (Path(hapticli.arms.__file__).parent / "planar4.toml").read_text()}
    for name, attach in (("with.mcap", True), ("without.mcap", False)):
        with SessionWriter(tmp_path / name, {"arm": arm}) as writer:
            if attach:
                writer.attach_reference(stl)
    code, out, err = run(rec, tmp_path / "with.mcap", *FAST, "--json")
    data = json.loads(out)
    assert code == 0 and data["volume"]["iou"] == pytest.approx((R_REC / R_REF) ** 3, rel=1e-6)
    # The session's table (z = 0) and the planar arm's plane (y = 0, from the arm file) are the defaults.
    assert data["settings"]["support"]["plane"].startswith("z=0") and "session's table" in err
    assert data["settings"]["plane"] == "y=0" and data["profile"]["plane"] == "y=0"
    code, out, _ = run(rec, tmp_path / "with.mcap", *FAST, "--json", "--plane", "x=0", "--support-plane", "z=-1")
    data = json.loads(out)
    assert data["settings"]["plane"] == "x=0" and data["settings"]["support"]["plane"].startswith("z=-1")
    # the library gives the CLI's defaults, from a path or a loaded session alike
    by_path, loaded = (
        load_reference(tmp_path / "with.mcap"),
        session_reference(load_session(tmp_path / "with.mcap", require=())),
    )
    for r in (by_path, loaded):
        assert str(r.arm_plane) == "y=0" and str(r.support()) == "z=0 (band 0.001)"
        assert r.mesh.volume == pytest.approx(trimesh.load(ref).volume, rel=1e-6)
    assert load_reference(ref).support() is None and load_reference(ref).arm_plane is None
    assert arm_plane(load_arm("arm6")) is None
    code, _, err = run(rec, tmp_path / "without.mcap", *FAST)
    assert code == 2 and "no reference.stl attachment" in error_line(err)
    (tmp_path / "truncated.mcap").write_bytes((tmp_path / "with.mcap").read_bytes()[:100])
    code, _, err = run(rec, tmp_path / "truncated.mcap", *FAST)
    assert code == 2 and error_line(err)
