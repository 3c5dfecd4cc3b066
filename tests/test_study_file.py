"""Study files: the shipped ones expand into the cells and sessions they promise; bad ones are refused
with one line and exit 2 before any work; the cache keys follow the inputs."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.study.cells import study_cells
from hapticli.study.file import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes"

GOOD = """
objects = ["stairs"]
contacts = [3]
seeds = 2
[variant.with]
normals = true
"""


def _refused(tmp_path: Path, text: str) -> str:
    study = tmp_path / "bad.toml"
    study.write_text(text)
    result = CliRunner().invoke(cli, ["study", str(study), "-o", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert not (tmp_path / "out").exists()  # refused before any work
    return lines[0]


def test_the_paper_study_records_26_sessions_for_its_64_cells() -> None:
    cells = study_cells(load_study(STUDIES / "paper.toml"))
    sessions = {c.score.contacts.session.key: c.score.contacts.session for c in cells}
    assert len(cells) == 2 * (10 + 10 + 3 * 2 * 2) == 64
    assert sorted(s.rays for s in sessions.values()) == [13] * 10 + [15] * 10 + [100] * 6
    nested = [c for c in cells if c.nested_in is not None]
    assert {(c.contacts, c.nested_in) for c in nested} == {(30, 100)} and len(nested) == 12


def test_the_ycb_study_takes_every_shared_mesh() -> None:
    study = load_study(STUDIES / "ycb.toml")
    objects = {o.label for grid in study.grids for o in grid.objects}
    assert objects == {p.stem for p in MESHES.glob("*.stl")}
    assert {a.label for grid in study.grids for a in grid.arms} == {"arm6"}


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("colour = 3\n" + GOOD, "bad.toml: unknown key 'colour'"),
        (GOOD.replace("seeds = 2", "seds = 2"), "did you mean 'seeds'"),
        (GOOD + "resolutoin = 64\n", "variant.with: unknown key 'resolutoin' (did you mean 'resolution'?)"),
        (GOOD.replace('"stairs"', '"teapot"'), "unknown object 'teapot'"),
        (GOOD.replace('"stairs"', '"parts/*.stl"'), "unknown object 'parts/*.stl'"),
        (GOOD.replace("seeds = 2", "seeds = []"), "empty grid: no seeds"),
        (GOOD.replace("contacts = [3]", ""), "empty grid: no contacts or plans"),
        (GOOD.replace('objects = ["stairs"]', "objects = []"), "empty grid: no objects"),
        (GOOD + "[[grid]]\nvariants = ['without']\n", "no [variant.without]"),
        (GOOD + "kernel = 'cubic'\n", "variant.with: kernel: unknown value 'cubic' (choose thin-plate"),
        (GOOD + "margin = 0.5\n", "variant.with: margin must be a finite number > 1"),
        (GOOD + "[evaluate]\ntau = '2 parsecs'\n", "is not a length"),
        (GOOD + "[summary]\nplot = 'surface.chamfer'\n", "unknown key 'surface.chamfer'"),
        (GOOD.replace("[3]", "[0]"), "contact counts must be at least 1"),
        ("objects = [", "TOML error"),
    ],
)
def test_a_bad_study_file_is_refused_with_one_line(tmp_path, text, says) -> None:
    assert says in _refused(tmp_path, text)


def test_cache_keys_follow_the_inputs_and_nothing_else(tmp_path) -> None:
    def keys(text: str) -> list[tuple[str, str, str]]:
        study = tmp_path / "s.toml"
        study.write_text(text)
        return [(c.score.contacts.session.key, c.score.mesh_key, c.score.key) for c in study_cells(load_study(study))]

    base = keys(GOOD)
    assert len({k[0] for k in base}) == 2  # two seeds, two sessions
    assert keys(GOOD.replace("normals = true", "normals = true\nkernel = 'thin-plate'")) == base  # the default
    assert keys("name = 'other'\n" + GOOD) == base  # labels are not inputs
    assert [k[0] for k in keys(GOOD + "resolution = 64\n")] == [k[0] for k in base]  # same sessions...
    assert all(a[1] != b[1] for a, b in zip(keys(GOOD + "resolution = 64\n"), base, strict=True))  # ...new meshes
    evaluated = keys(GOOD + "[evaluate]\nsamples = 1000\n")
    assert [k[1] for k in evaluated] == [k[1] for k in base] and all(
        a[2] != b[2] for a, b in zip(evaluated, base, strict=True)
    )
    assert all(a[0] != b[0] for a, b in zip(keys(GOOD.replace("[3]", "[4]")), base, strict=True))


def test_a_mesh_object_is_known_by_its_content_not_its_path(tmp_path) -> None:
    from hapticli.sim.objects import make_object

    def session_keys(folder: Path) -> set[str]:
        (folder / "s.toml").write_text(GOOD.replace('"stairs"', '"meshes/*.stl"'))
        return {c.score.contacts.session.key for c in study_cells(load_study(folder / "s.toml"))}

    for folder in ("a", "b"):
        (tmp_path / folder / "meshes").mkdir(parents=True)
    make_object("stairs").export(tmp_path / "a" / "meshes" / "part.stl")
    (tmp_path / "b" / "meshes" / "part.stl").write_bytes((tmp_path / "a" / "meshes" / "part.stl").read_bytes())
    assert session_keys(tmp_path / "a") == session_keys(tmp_path / "b")
    make_object("halfpipe").export(tmp_path / "b" / "meshes" / "part.stl")
    assert session_keys(tmp_path / "a").isdisjoint(session_keys(tmp_path / "b"))
