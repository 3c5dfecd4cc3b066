"""Contacts files: PLY (ascii, binary) and CSV round trips, extra properties, and bad input."""

import numpy as np
import pytest

from hapticli.errors import InputError
from hapticli.io.contacts import Contacts, clean_contacts, read_contacts, write_contacts


def _contacts(n=5):
    rng = np.random.default_rng(3)
    n_ = rng.normal(size=(n, 3))
    return Contacts(
        rng.normal(size=(n, 3)),
        n_ / np.linalg.norm(n_, axis=1, keepdims=True),
        np.arange(n) * 0.5,
        np.linspace(0.2, 1, n),
    )


@pytest.mark.parametrize("name", ["c.ply", "c.csv"])
def test_round_trip(tmp_path, name):
    c = _contacts()
    write_contacts(tmp_path / name, c)
    back = read_contacts(tmp_path / name)
    np.testing.assert_allclose(back.points, c.points, rtol=1e-8)
    np.testing.assert_allclose(back.normals, c.normals, rtol=1e-8)
    np.testing.assert_allclose(back.t, c.t)
    np.testing.assert_allclose(back.confidence, c.confidence)
    assert not list(tmp_path.glob(".*part"))


def test_ascii_ply_with_extra_properties_and_faces(tmp_path):
    text = """ply
format ascii 1.0
comment written by hand
element vertex 2
property float x
property float y
property float z
property uchar red
property float nx
property float ny
property float nz
element face 0
property list uchar int vertex_indices
end_header
0 0 0 255 0 0 1
1 2 3 10 1 0 0
"""
    (tmp_path / "a.ply").write_text(text)
    c = read_contacts(tmp_path / "a.ply")
    np.testing.assert_allclose(c.points, [[0, 0, 0], [1, 2, 3]])
    np.testing.assert_allclose(c.normals, [[0, 0, 1], [1, 0, 0]])
    assert set(c.extra) == {"red"}


def test_binary_big_endian_ply(tmp_path):
    head = (
        "ply\nformat binary_big_endian 1.0\nelement vertex 1\n"
        + "".join(f"property float {k}\n" for k in ("x", "y", "z", "nx", "ny", "nz"))
        + "end_header\n"
    )
    (tmp_path / "b.ply").write_bytes(head.encode() + np.array([1, 2, 3, 0, 1, 0], ">f4").tobytes())
    c = read_contacts(tmp_path / "b.ply")
    np.testing.assert_allclose(c.points, [[1, 2, 3]])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"a,b,c\n1,2,3\n", "header naming"),
        (b"x,y,z,nx\n1,2,3,4\n", "missing column"),
        (b"x,y,z,nx,ny,nz\n1,2,oops,0,0,1\n", "bad CSV row"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a PLY or CSV"),
        (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n", "fewer"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nend_header\n\x00", "truncated"),
    ],
)
def test_bad_files(tmp_path, content, message):
    (tmp_path / "bad").write_bytes(content)
    with pytest.raises(InputError, match=message):
        read_contacts(tmp_path / "bad")


def test_cleaning_normalises_merges_and_rejects():
    c = Contacts(np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0.0]]), np.array([[0, 0, 2], [0, 2, 0], [3, 0, 0.0]]))
    out = clean_contacts(c, "test")
    assert len(out) == 2
    np.testing.assert_allclose(np.linalg.norm(out.normals, axis=1), 1)
    np.testing.assert_allclose(out.normals[0], [0, np.sqrt(0.5), np.sqrt(0.5)])
    with pytest.raises(InputError, match="NaN"):
        clean_contacts(Contacts(np.array([[np.nan, 0, 0], [1, 0, 0]]), np.ones((2, 3))), "t")
    with pytest.raises(InputError, match="zero-length"):
        clean_contacts(Contacts(np.eye(3), np.zeros((3, 3))), "t")
    with pytest.raises(InputError, match="at least 2"):
        clean_contacts(Contacts(np.zeros((1, 3)), np.ones((1, 3))), "t")
    with pytest.raises(InputError, match="opposite"):
        clean_contacts(Contacts(np.zeros((2, 3)), np.array([[0, 0, 1], [0, 0, -1.0]])), "t")
