"""Contacts files that do not add up are refused, never read as something else (issue 18's case 7, issue
15's PLY part), and a hapticli contacts file that was altered in any byte or cut short is never read as
good data (the fuzz test).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from as_user import cli, one_error

from hapticli.errors import InputError
from hapticli.io.contacts import Contacts, read_contacts, write_contacts

HEADER = "x,y,z,nx,ny,nz"
ROWS = "0.1,0,0.05,0,0,1\n0.2,0,0.05,0,0,1\n0.3,0,0.06,0,0.6,0.8\n"


def _ply(*lines: str, body: bytes = b"", end: bytes = b"end_header\n") -> bytes:
    return ("\n".join(["ply", *lines]) + "\n").encode() + end + body


VERTEX = [f"property float {c}" for c in HEADER.split(",")]
BAD_FILES = {
    # CSV
    "header longer than the rows": (f"{HEADER},t\n" + ROWS * 7).encode(),
    "a row longer than the header": f"{HEADER}\n{ROWS}0.4,0,0,0,0,1,9\n".encode(),
    "a column named twice": f"{HEADER},x\n" + "".join(r + ",1\n" for r in ROWS.splitlines()),
    "normals named twice": f"{HEADER},normal_x\n" + "".join(r + ",1\n" for r in ROWS.splitlines()),
    "a NaN time": f"{HEADER},t\n" + "".join(r + ",nan\n" for r in ROWS.splitlines()),
    "an infinite position": f"{HEADER}\ninf,0,0,0,0,1\n".encode(),
    "a confidence above 1": f"{HEADER},confidence\n" + "".join(r + ",1.5\n" for r in ROWS.splitlines()),
    "a CSV cut mid-line": f"{HEADER}\n{ROWS}0.4,0,0.0".encode(),
    # PLY
    "vertex count -1": _ply("format ascii 1.0", "element vertex -1", *VERTEX, body=b"0 0 0 0 0 1\n"),
    "vertex count abc": _ply("format ascii 1.0", "element vertex abc", *VERTEX, body=b"0 0 0 0 0 1\n"),
    "a header without its newline": _ply("format ascii 1.0", "element vertex 0", *VERTEX, end=b"end_header"),
    "a count below the data (ascii)": _ply(
        "format ascii 1.0", "element vertex 1", *VERTEX, body=b"0 0 0 0 0 1\n1 0 0 0 0 1\n"
    ),
    "a count above the data (ascii)": _ply("format ascii 1.0", "element vertex 3", *VERTEX, body=b"0 0 0 0 0 1\n"),
    "a count below the data (binary)": _ply(
        "format binary_little_endian 1.0", "element vertex 1", *VERTEX, body=np.zeros(12, "<f4").tobytes()
    ),
    "a property named twice": _ply("format ascii 1.0", "element vertex 1", *VERTEX, VERTEX[0], body=b"0 " * 7 + b"\n"),
    "a line with too many values": _ply("format ascii 1.0", "element vertex 1", *VERTEX, body=b"0 0 0 0 0 1 7\n"),
    "an unknown header line": _ply("format ascii 1.0", "elemnt vertex 1", *VERTEX, body=b"0 0 0 0 0 1\n"),
    "a NaN normal": _ply("format ascii 1.0", "element vertex 1", *VERTEX, body=b"0 0 0 0 nan 1\n"),
}


@pytest.mark.parametrize("content", BAD_FILES.values(), ids=BAD_FILES.keys())
def test_a_contacts_file_that_does_not_add_up_is_refused(tmp_path: Path, content: str | bytes) -> None:
    path = tmp_path / "contacts.csv"
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    with pytest.raises(InputError, match=str(path)):
        read_contacts(path)


def test_reconstruct_refuses_a_lying_header_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "contacts.csv"
    path.write_text(f"{HEADER},t\n" + ROWS * 7)
    one_error(cli("reconstruct", path, "-o", tmp_path / "m.stl"), str(path), "line 2 has 6 values")
    assert not (tmp_path / "m.stl").exists()


@pytest.mark.parametrize("names", [["nx", "ny", "nz"], ["normal_x", "normal_y", "normal_z"]])
def test_ply_normals_by_either_common_name_with_the_vertices_after_other_elements(
    tmp_path: Path, names: list[str]
) -> None:
    props = [f"property double {c}" for c in ("x", "y", "z", *names)] + ["property uchar red"]
    vertices = np.array([[0.1, 0.0, 0.05, 0.0, 0.0, 1.0], [0.2, 0.0, 0.05, 0.6, 0.0, 0.8]])
    body = b""
    face = np.array([3], "<u1").tobytes() + np.array([0, 1, 1], "<i4").tobytes()
    rows = np.zeros(2, dtype=[("v", "<f8", 6), ("red", "u1")])
    rows["v"], rows["red"] = vertices, [10, 20]
    body = face + rows.tobytes() + np.array([7.5], "<f4").tobytes()
    header = [
        "format binary_little_endian 1.0",
        "comment faces first, then the vertices, then a camera",
        "element face 1",
        "property list uchar int vertex_indices",
        "element vertex 2",
        *props,
        "element camera 1",
        "property float focal",
    ]
    path = tmp_path / "contacts.ply"
    path.write_bytes(_ply(*header, body=body))
    c = read_contacts(path)
    np.testing.assert_array_equal(c.points, vertices[:, :3])
    np.testing.assert_array_equal(c.normals, vertices[:, 3:])
    np.testing.assert_array_equal(c.extra["red"], [10, 20])


def _sample_contacts() -> Contacts:
    rng = np.random.default_rng(5)
    n = rng.normal(size=(12, 3))
    return Contacts(
        rng.uniform(-0.1, 0.1, (12, 3)), n / np.linalg.norm(n, axis=1, keepdims=True), np.arange(12.0), rng.random(12)
    )


def _same(a: Contacts, b: Contacts) -> bool:
    pairs = [(a.points, b.points), (a.normals, b.normals), (a.t, b.t), (a.confidence, b.confidence)]
    return set(a.extra) == set(b.extra) and all(np.array_equal(x, y) for x, y in pairs)


@pytest.mark.parametrize("name", ["contacts.ply", "contacts.csv"])
def test_fuzz_an_altered_or_cut_contacts_file_is_never_read_as_good(tmp_path: Path, name: str) -> None:
    """Random truncations and byte flips of the files hapticli writes: each read either refuses the file
    with an InputError or gives exactly the contacts written (a flip in a comment's text changes nothing);
    never another exception, never other numbers."""
    path = tmp_path / name
    write_contacts(path, _sample_contacts())
    original = path.read_bytes()
    written = read_contacts(path)
    rng = np.random.default_rng(18)
    outcomes = {"refused": 0, "identical": 0}
    for trial in range(600):
        data = bytearray(original)
        if trial % 3 == 0:
            data = data[: rng.integers(0, len(data))]
        else:
            for _ in range(1 + trial % 2):  # one byte, or two
                data[rng.integers(len(data))] ^= int(rng.integers(1, 256))
        altered = tmp_path / f"altered{Path(name).suffix}"
        altered.write_bytes(bytes(data))
        try:
            back = read_contacts(altered)
        except InputError:
            outcomes["refused"] += 1
            continue
        assert _same(back, written), f"trial {trial}: altered data read as good"
        outcomes["identical"] += 1
    assert outcomes["refused"] > 500, outcomes


FOREIGN = {
    "ascii PLY": _ply(
        "format ascii 1.0",
        "element vertex 3",
        "property float x\nproperty float y\nproperty float z\nproperty uchar red",
        "property float normal_x\nproperty float normal_y\nproperty float normal_z",
        "element face 1",
        "property list uchar int vertex_indices",
        body=b"0 0 0 255 0 0 1\n1 2 3 10 1 0 0\n1 2 4 10 1 0 0\n3 0 1 2\n",
    ),
    "big-endian PLY": _ply(
        "format binary_big_endian 1.0",
        "element face 1",
        "property list uchar int vertex_indices",
        "element vertex 2",
        *VERTEX,
        body=bytes([3]) + np.array([0, 1, 1], ">i4").tobytes() + np.arange(12, dtype=">f4").tobytes(),
    ),
    "CSV": b'# from elsewhere\nx,y,z,nx,ny,nz,t\n0,0,0,0,0,1,0.5\n"1",1,1,0,1,0,0.7\n',
}


@pytest.mark.parametrize("original", FOREIGN.values(), ids=FOREIGN.keys())
def test_fuzz_another_tools_contacts_file_never_crashes_the_reader(tmp_path: Path, original: bytes) -> None:
    """Files without hapticli's checksum can only be checked for their structure; whatever is done to them,
    reading gives contacts or an InputError, never another exception."""
    path = tmp_path / "foreign.ply"
    path.write_bytes(original)
    assert len(read_contacts(path)) in (2, 3)
    rng = np.random.default_rng(15)
    refused = 0
    for trial in range(1500):
        data = bytearray(original)
        if trial % 3 == 0:
            data = data[: rng.integers(0, len(data))]
        else:
            for _ in range(1 + trial % 3):
                data[rng.integers(len(data))] ^= int(rng.integers(1, 256))
        path.write_bytes(bytes(data))
        try:
            read_contacts(path)
        except InputError:
            refused += 1
    assert refused > 1200


def test_fuzzed_contacts_through_the_command_line_are_one_line(tmp_path: Path) -> None:
    path = tmp_path / "contacts.ply"
    write_contacts(path, _sample_contacts())
    data = bytearray(path.read_bytes())
    data[len(data) - 20] ^= 0x40  # one bit of the last contact's confidence
    path.write_bytes(bytes(data))
    one_error(cli("reconstruct", path, "-o", tmp_path / "m.stl"), str(path), "checksum mismatch")
    cut = tmp_path / "cut.csv"
    write_contacts(cut, _sample_contacts())
    cut.write_bytes(cut.read_bytes()[:-30])
    one_error(cli("reconstruct", cut, "-o", tmp_path / "m.stl"), str(cut))
    assert not (tmp_path / "m.stl").exists()
