"""The generated test objects have the documented shape; STL files are scaled and set on the table."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from support.shared import shared_mesh

from hapticli.errors import InputError
from hapticli.sim.objects import (
    DEPTH,
    halfpipe_profile,
    load_stl,
    make_object,
    object_mesh,
    place_on_table,
    stairs_profile,
)


def _height_at(mesh: trimesh.Trimesh, x: float, y: float = 0.0) -> float:
    """Top surface height at (x, y), by a ray straight down."""
    locs, _, _ = mesh.ray.intersects_location([[x, y, 1.0]], [[0.0, 0.0, -1.0]])
    return float(locs[:, 2].max())


def _shoelace(poly: np.ndarray) -> float:
    x, z = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1)))


@pytest.mark.parametrize("name", ["stairs", "halfpipe"])
def test_generated_objects_are_watertight_volumes_on_the_table(name):
    m = make_object(name)
    assert m.is_watertight and m.is_volume and m.is_winding_consistent
    assert m.bounds[0][2] == pytest.approx(0.0, abs=1e-12)
    assert m.bounds[0][1] == pytest.approx(-DEPTH / 2) and m.bounds[1][1] == pytest.approx(DEPTH / 2)
    assert m.bounds[0][0] == pytest.approx(-0.075) and m.bounds[1][0] == pytest.approx(0.075)
    profile = stairs_profile() if name == "stairs" else halfpipe_profile()
    assert _shoelace(profile) > 0  # counter-clockwise
    assert m.volume == pytest.approx(_shoelace(profile) * DEPTH, rel=1e-9)


def test_stairs_dimensions():
    m = make_object("stairs")
    assert m.extents == pytest.approx([0.15, 0.08, 0.10])
    # steps facing -x: treads at 0.030 and 0.050, the flat top at 0.100, the 45 degree face, the vertical face
    for x, z in [(-0.0625, 0.030), (-0.0375, 0.050), (0.0, 0.100), (0.05, 0.075), (0.07, 0.055)]:
        assert _height_at(m, x, 0.01) == pytest.approx(z, abs=1e-9)
    # the angled face's normal is 45 degrees from vertical, towards +x
    normals = m.face_normals[(m.face_normals[:, 0] > 0.1) & (m.face_normals[:, 2] > 0.1)]
    np.testing.assert_allclose(normals, np.tile([np.sqrt(0.5), 0.0, np.sqrt(0.5)], (len(normals), 1)), atol=1e-9)


def test_halfpipe_dimensions():
    m = make_object("halfpipe")
    assert m.extents == pytest.approx([0.15, 0.08, 0.08])
    assert _height_at(m, 0.0) == pytest.approx(0.03, abs=1e-9)  # dent bottom: 0.08 - radius 0.05
    assert _height_at(m, 0.06) == pytest.approx(0.08, abs=1e-9)  # horizontal outer top
    # inside the dent the surface follows the circle of radius 0.05 about (0, 0.08)
    for x in (-0.04, -0.02, 0.03):
        assert _height_at(m, x) == pytest.approx(0.08 - np.sqrt(0.05**2 - x**2), abs=2e-4)


def test_stl_is_scaled_to_its_longest_side_and_set_on_the_table(tmp_path):
    box = trimesh.creation.box([30.0, 10.0, 20.0])  # a "millimetre" file, centred on the origin
    box.apply_translation([100.0, 50.0, 7.0])
    path = tmp_path / "box.stl"
    box.export(path)
    m = load_stl(path, longest_side=0.12)
    assert m.extents == pytest.approx([0.12, 0.04, 0.08])
    assert m.bounds[0] == pytest.approx([-0.06, -0.02, 0.0])
    assert object_mesh(str(path), 0.12).extents == pytest.approx([0.12, 0.04, 0.08])


def test_shared_mesh_loads_watertight():
    m = object_mesh(str(shared_mesh("YcbCrackerBox.stl")), 0.15)  # a real YCB object, in metres
    assert m.is_watertight
    assert max(m.extents) == pytest.approx(0.15)
    assert m.bounds[0][2] == pytest.approx(0.0, abs=1e-12)


def test_place_on_table_turns_and_moves():
    m = place_on_table(make_object("stairs"), [0.22, 0.05], yaw=np.pi / 2)
    assert m.bounds[0] == pytest.approx([0.22 - 0.04, 0.05 - 0.075, 0.0])
    assert m.bounds[1] == pytest.approx([0.22 + 0.04, 0.05 + 0.075, 0.10])


def test_unknown_object_and_missing_file_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="unknown object 'pyramid'"):
        object_mesh("pyramid")
    with pytest.raises(InputError, match="no such mesh file"):
        object_mesh(str(tmp_path / "none.stl"))
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"solid nothing\nendsolid nothing\n")
    with pytest.raises(InputError, match=r"bad\.stl"):
        object_mesh(str(bad))
