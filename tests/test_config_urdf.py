"""Arms described by a URDF (issue 15): the shipped twins give the forward kinematics of their TOML
originals, `record --arm` takes one, and a broken URDF description gets one line naming what is wrong."""

from __future__ import annotations

import io
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.config.arm import arm_from_text, load_arm
from hapticli.errors import ConfigError
from hapticli.kinematics.chain import forward, link_poses
from hapticli.session.reader import load_session

ARMS = resources.files("hapticli.arms")


def twin(name: str) -> Path:
    return Path(str(ARMS.joinpath(f"{name}_urdf.toml")))


@pytest.mark.parametrize("name", ["planar4", "arm6"])
def test_urdf_twin_has_the_same_forward_kinematics(name: str) -> None:
    toml, urdf = load_arm(name), load_arm(twin(name))
    assert [j.name for j in urdf.joints] == [j.name for j in toml.joints]
    for a, b in zip(toml.joints, urdf.joints, strict=True):
        assert (a.lower, a.upper, a.max_velocity, a.node_id) == (b.lower, b.upper, b.max_velocity, b.node_id)
    q = np.random.default_rng(15).uniform(toml.lower, toml.upper, (2000, toml.dof))
    (R1, p1), (R2, p2) = forward(toml, q), forward(urdf, q)
    assert np.abs(p1 - p2).max() <= 1e-9
    assert np.abs(R1 - R2).max() <= 1e-9
    np.testing.assert_allclose(link_poses(toml, q[0])[1], link_poses(urdf, q[0])[1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["planar4", "arm6"])
def test_chain_folding_agrees_with_yourdfpys_own_kinematics(name: str) -> None:
    """Independent of the TOML twin: yourdfpy's scene-graph forward kinematics of the same URDF, with a
    tool frame turned by arbitrary roll-pitch-yaw to exercise the folding of fixed joints."""
    text = Path(str(ARMS.joinpath(f"{name}.urdf"))).read_text()
    text = text.replace('rpy="0 1.5707963267948966 0"', 'rpy="0.3 -1.1 2.5"')
    arm = arm_from_text(twin(name).read_text(), "twin", urdf_text=text)
    robot = yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False)
    for q in np.random.default_rng(5).uniform(arm.lower, arm.upper, (20, arm.dof)):
        robot.update_cfg(dict(zip([j.name for j in arm.joints], q, strict=True)))
        T = robot.get_transform("fingertip", "base")
        R, p = forward(arm, q)
        np.testing.assert_allclose(p, T[:3, 3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(R, T[:3, :3], rtol=0, atol=1e-9)


def _arm_file(tmp_path: Path, urdf_text: str, tip: str = "fingertip", extra: str = "") -> Path:
    (tmp_path / "robot.urdf").write_text(urdf_text)
    text = twin("planar4").read_text().replace('tip_link = "fingertip"', f'tip_link = "{tip}"') + extra
    arm = tmp_path / "arm.toml"
    arm.write_text(text.replace('file = "planar4.urdf"', 'file = "robot.urdf"'))
    return arm


def test_bad_urdf_descriptions_name_the_problem(tmp_path: Path) -> None:
    good = Path(str(ARMS.joinpath("planar4.urdf"))).read_text()
    with pytest.raises(
        ConfigError, match=r"urdf.tip_link 'fingertp' is not a link of the URDF; did you mean 'fingertip'\?"
    ):
        load_arm(_arm_file(tmp_path, good, tip="fingertp"))
    with pytest.raises(ConfigError, match="not a readable URDF"):
        load_arm(_arm_file(tmp_path, good[: len(good) // 2]))
    with pytest.raises(ConfigError, match="must name the URDF chain's movable joints from base to tip"):
        load_arm(_arm_file(tmp_path, good.replace('name="wrist"', 'name="wrist_pitch"')))
    with pytest.raises(ConfigError, match="joint 'elbow' of the URDF chain is prismatic"):
        load_arm(_arm_file(tmp_path, good.replace('name="elbow" type="revolute"', 'name="elbow" type="prismatic"')))
    with pytest.raises(ConfigError, match=r"\[tip\]: the fingertip frame is the URDF's"):
        load_arm(_arm_file(tmp_path, good, extra="\n[tip]\norigin_xyz = [0.05, 0.0, 0.0]\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        arm = _arm_file(tmp_path, good)
        (tmp_path / "robot.urdf").unlink()
        load_arm(arm)


def test_a_urdf_whose_tip_link_is_missing_is_one_line_exit_2(tmp_path: Path) -> None:
    good = Path(str(ARMS.joinpath("planar4.urdf"))).read_text()
    no_tip = good.replace('<link name="fingertip"/>', "").replace('child link="fingertip"', 'child link="finger_link"')
    arm = _arm_file(tmp_path, no_tip)
    for args in (
        ["record", "--sim", "stairs", "--arm", str(arm), "-o", str(tmp_path / "s.mcap")],
        ["detect", str(tmp_path / "robot_bag"), "--arm", str(arm), "-o", str(tmp_path / "c.ply")],
    ):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 2 and result.stderr.count("\n") == 1, result.output
        assert "urdf.tip_link 'fingertip' is not a link of the URDF" in result.stderr
    assert not (tmp_path / "s.mcap").exists() and not (tmp_path / "c.ply").exists()


def test_record_takes_a_urdf_arm_and_the_session_keeps_its_urdf(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    result = CliRunner().invoke(
        cli, ["-q", "record", "--sim", "stairs", "--arm", str(twin("planar4")), "--contacts", "2", "-o", str(path)]
    )
    assert result.exit_code == 0, result.output
    s = load_session(path)
    assert "<robot" in s.metadata["arm"]["urdf"]
    arm = s.arm()  # from the metadata alone: the URDF file is not read again
    q = np.random.default_rng(2).uniform(arm.lower, arm.upper, (50, arm.dof))
    assert np.abs(forward(arm, q)[1] - forward(load_arm("planar4"), q)[1]).max() <= 1e-9
    detected = CliRunner().invoke(cli, ["detect", str(path), "-o", "-"])
    assert detected.exit_code == 0 and len(detected.stdout.splitlines()) == 4  # checksum, header, 2 contacts
