"""Hostile input to `hapticli reconstruct` (issue 18, cases 6 and 9): one line, exit 2, nothing written.

Case 6: a grid or a contact set too large for the memory is refused from an estimate, before anything is
allocated, with the estimate and the limit in the message. Case 9: every numeric option finite and in
range (NaN used to crash --margin and let --depth write an empty, open STL with exit 0).
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.io.contacts import Contacts, write_contacts
from hapticli.reconstruction import ReconstructOptions, reconstruct


def _sphere(path, n=40, radius=0.05):
    p = np.random.default_rng(3).normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    write_contacts(path, Contacts(radius * p, p))
    return path


def _circle(path, n=16):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.column_stack([0.04 * np.cos(a), np.zeros_like(a), 0.04 * np.sin(a)])
    write_contacts(path, Contacts(p, p / 0.04))
    return path


def _refused(tmp_path, src, args, flag):
    out = tmp_path / "m.stl"
    r = CliRunner().invoke(cli, ["reconstruct", str(src), "-o", str(out), *args])
    assert r.exit_code == 2, r.output
    last = r.output.splitlines()[-1]  # progress lines may come first
    assert last.startswith("error:") and r.output.count("error:") == 1, r.output
    assert flag in last and "Traceback" not in r.output
    assert not out.exists() and not list(tmp_path.glob(".*part"))
    return last


NUMERIC = ["--margin", "--length-scale", "--value-noise", "--normal-noise", "--depth"]


@pytest.mark.parametrize("flag", NUMERIC)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "0", "-1"])
def test_every_numeric_option_finite_and_in_range(tmp_path, flag, value):
    src = _circle(tmp_path / "c.csv") if flag == "--depth" else _sphere(tmp_path / "c.ply")
    _refused(tmp_path, src, [flag, value, "--resolution", "16"], flag)


def test_nan_depth_writes_no_open_mesh(tmp_path):
    _refused(tmp_path, _circle(tmp_path / "c.csv"), ["--depth", "nan"], "--depth")


@pytest.mark.parametrize(("args", "flag"), [(["--support-plane", "z=nan"], "--support-plane")])
def test_non_finite_plane(tmp_path, args, flag):
    _refused(tmp_path, _sphere(tmp_path / "c.ply"), args, flag)


def test_huge_resolution_refused_from_an_estimate(tmp_path):
    message = _refused(tmp_path, _sphere(tmp_path / "c.ply"), ["--resolution", "100000"], "--resolution")
    assert message.count("GiB") >= 2  # the estimate and the limit


def test_two_million_contacts_refused_from_an_estimate(tmp_path):
    rng = np.random.default_rng(0)
    n = 2_000_000
    p = rng.normal(size=(n, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    src = tmp_path / "many.ply"
    write_contacts(src, Contacts(0.05 * p * (1 + 1e-3 * rng.random((n, 1))), p))
    message = _refused(tmp_path, src, ["--resolution", "32"], "2000000 contacts")
    assert message.count("GiB") >= 2


def test_library_errors_name_parameters_not_flags():
    p = np.random.default_rng(1).normal(size=(20, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    for opts in (ReconstructOptions(resolution=100_000), ReconstructOptions(depth=float("nan"))):
        with pytest.raises(Exception, match=r"^(?!.*--)") as info:
            reconstruct(0.05 * p, p, opts)
        assert "resolution" in str(info.value) or "depth" in str(info.value)


def test_valid_options_still_reconstruct(tmp_path):
    out = tmp_path / "m.stl"
    r = CliRunner().invoke(
        cli, ["reconstruct", str(_sphere(tmp_path / "c.ply")), "-o", str(out), "--margin", "2", "--resolution", "24"]
    )
    assert r.exit_code == 0, r.output
    assert trimesh.load(out).is_watertight
