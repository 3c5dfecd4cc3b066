"""Issue 15: recordings hapticli did not write. A session converted by rosbags' converter to a ROS 1 bag and
to a rosbag2 sqlite3 bag, and rewritten as another robot's recording (a standard sensor_msgs/Imu on
/imu/data and sensor_msgs/JointState on /joint_states, nothing else), give the same contacts as the
session itself; bad foreign input gets one line and exit 2."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner, Result
from mcap.reader import make_reader
from rosbags.convert.converter import convert
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hapticli.cli.main import cli

STORE = get_typestore(Stores.ROS2_HUMBLE)
IMU, JOINTS = "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState"


def run(*args: str) -> Result:
    return CliRunner().invoke(cli, list(args))


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("foreign") / "session.mcap"
    result = run("-q", "record", "--sim", "stairs", "--contacts", "3", "-o", str(path))
    assert result.exit_code == 0, result.output
    return path


def rewrite(
    session: Path,
    dst: Path,
    imu: Callable[[Any, Any], Any] | None = None,
    joints: Callable[[Any], Any] | None = None,
    storage: StoragePlugin = StoragePlugin.MCAP,
) -> Path:
    """The session as another robot's rosbag2 bag: only /fingertip/imu (as /imu/data) and /joint_states,
    no metadata, messages optionally edited (imu(msg, gravity-compensated Vector3Stamped), joints(msg))."""
    with open(session, "rb") as f, Writer(dst, version=8, storage_plugin=storage) as w:
        out = {
            "/fingertip/imu": w.add_connection("/imu/data", IMU, typestore=STORE),
            "/joint_states": w.add_connection("/joint_states", JOINTS, typestore=STORE),
        }
        reader = make_reader(f)
        linear = {
            m.log_time: STORE.deserialize_cdr(m.data, "geometry_msgs/msg/Vector3Stamped")
            for _, _, m in reader.iter_messages(topics=["/fingertip/linear_acceleration"])
        }
        for _, channel, m in reader.iter_messages(topics=list(out)):
            data = m.data
            if channel.topic == "/fingertip/imu" and imu is not None:
                msg = STORE.deserialize_cdr(data, IMU)
                data = STORE.serialize_cdr(imu(msg, linear.get(m.log_time)), IMU)
            if channel.topic == "/joint_states" and joints is not None:
                data = STORE.serialize_cdr(joints(STORE.deserialize_cdr(data, JOINTS)), JOINTS)
            w.write(out[channel.topic], m.log_time, data)
    return dst


def contacts_of(*args: str) -> np.ndarray:
    result = run("detect", *args, "-o", "-")
    assert result.exit_code == 0, result.stderr
    # below hapticli's checksum comment line and the header
    return np.loadtxt(result.stdout.splitlines()[2:], delimiter=",").reshape(-1, 8)


def assert_same_contacts(a: np.ndarray, b: np.ndarray) -> None:
    assert len(a) == len(b) >= 2
    assert np.abs(a[:, :3] - b[:, :3]).max() <= 0.5e-3  # m
    angles = np.degrees(np.arccos(np.clip(np.sum(a[:, 3:6] * b[:, 3:6], axis=1), -1.0, 1.0)))
    assert angles.max() <= 0.5


@pytest.fixture(scope="module")
def original(session: Path) -> np.ndarray:
    return contacts_of(str(session))


def _convert(src: Path, dst: Path, storage: str = "sqlite3") -> Path:
    convert([src], dst, storage, 8, None, "file", None, None, [], [], [], [])
    return dst


def test_converted_to_ros1_and_sqlite3_give_the_same_contacts(session: Path, original: np.ndarray, tmp_path: Path):
    ros1 = _convert(session, tmp_path / "session.bag")
    sqlite = _convert(session, tmp_path / "session_db3")
    for path in (ros1, sqlite, sqlite / "session_db3.db3"):
        assert_same_contacts(original, contacts_of(str(path), "--arm", "planar4"))


def test_another_robots_recording_gives_the_same_contacts(session: Path, original: np.ndarray, tmp_path: Path):
    bag = rewrite(session, tmp_path / "robot")
    result = run("-v", "detect", str(bag), "--arm", "planar4", "--imu-topic", "/imu/data", "-o", "-")
    assert "acceleration includes gravity (REP 145; from the data" in result.stderr, result.stderr
    assert_same_contacts(original, contacts_of(str(bag), "--arm", "planar4", "--imu-topic", "/imu/data"))
    # the bag's storage file alone (an MCAP of another writer), and a sqlite3 bag of the same
    assert_same_contacts(original, contacts_of(str(bag / "robot.mcap"), "--arm", "planar4"))
    db = rewrite(session, tmp_path / "robot_db", storage=StoragePlugin.SQLITE3)
    assert_same_contacts(original, contacts_of(str(db), "--arm", "planar4"))


def test_acceleration_without_gravity_is_told_from_the_data(session: Path, original: np.ndarray, tmp_path: Path):
    def without_gravity(msg: Any, linear: Any) -> Any:
        return dataclasses.replace(msg, linear_acceleration=linear.vector)

    bag = rewrite(session, tmp_path / "robot", imu=without_gravity)
    result = run("-v", "detect", str(bag), "--arm", "planar4", "-o", "-")
    assert result.exit_code == 0 and "acceleration already without gravity (from the data" in result.stderr
    assert_same_contacts(original, contacts_of(str(bag), "--arm", "planar4"))
    forced = run("-v", "detect", str(bag), "--arm", "planar4", "--gravity", "included", "-o", "-")
    assert forced.exit_code == 0 and "acceleration includes gravity (REP 145; as --gravity says" in forced.stderr


def test_joints_are_matched_by_name_and_extra_ones_ignored(session: Path, original: np.ndarray, tmp_path: Path):
    def shuffled_with_a_gripper(msg: Any) -> Any:
        order = [3, 1, 0, 2]
        return dataclasses.replace(
            msg,
            name=["gripper", *[msg.name[i] for i in order]],
            position=np.array([0.01, *msg.position[order]]),
            velocity=np.array([0.0, *msg.velocity[order]]),
        )

    bag = rewrite(session, tmp_path / "robot", joints=shuffled_with_a_gripper)
    assert_same_contacts(original, contacts_of(str(bag), "--arm", "planar4"))


def test_joint_states_without_velocities_are_differentiated(session: Path, original: np.ndarray, tmp_path: Path):
    bag = rewrite(session, tmp_path / "robot", joints=lambda m: dataclasses.replace(m, velocity=np.zeros(0)))
    found = contacts_of(str(bag), "--arm", "planar4")
    assert len(found) == len(original)
    assert np.abs(found[:, :3] - original[:, :3]).max() <= 2e-3


def test_info_and_reconstruct_read_a_bag(session: Path, tmp_path: Path):
    bag = _convert(session, tmp_path / "session.bag")
    result = run("info", str(bag))
    assert result.exit_code == 0 and "ROS" not in result.stderr
    assert "/fingertip/imu" in result.stdout and "profile     ros1" in result.stdout
    mesh = tmp_path / "mesh.stl"
    result = run("reconstruct", str(bag), "--arm", "planar4", "--depth", "0.08", "-o", str(mesh))
    assert result.exit_code == 0, result.stderr
    assert mesh.stat().st_size > 1000


def _error(*args: str) -> str:
    result = run(*args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_bad_foreign_input_gets_one_line_naming_it(session: Path, tmp_path: Path):
    bag = rewrite(session, tmp_path / "robot")
    out = ["-o", str(tmp_path / "c.ply")]
    assert "no topic /imu/raw (--imu-topic); sensor_msgs/msg/Imu topics: /imu/data" in _error(
        "detect", str(bag), "--arm", "planar4", "--imu-topic", "/imu/raw", *out
    )
    assert "does not say which arm" in _error("detect", str(bag), *out)
    assert "no messages on /arm/joint_states" in _error(
        "detect", str(bag), "--arm", "planar4", "--joints-topic", "/arm/joint_states", *out
    )

    def no_orientation(msg: Any, _: Any) -> Any:
        covariance = msg.orientation_covariance.copy()
        covariance[0] = -1.0
        return dataclasses.replace(msg, orientation_covariance=covariance)

    blind = rewrite(session, tmp_path / "blind", imu=no_orientation)
    assert "/imu/data has no orientation" in _error("detect", str(blind), "--arm", "planar4", *out)

    def renamed(msg: Any) -> Any:
        return dataclasses.replace(msg, name=[f"joint_{i}" for i in range(len(msg.name))])

    other_names = rewrite(session, tmp_path / "names", joints=renamed)
    message = _error("detect", str(other_names), "--arm", "planar4", *out)
    assert "no joint 'shoulder'" in message and "joint_0" in message

    def without_wrist(msg: Any) -> Any:
        keep = [i for i, n in enumerate(msg.name) if n != "wrist"]
        return dataclasses.replace(
            msg, name=[msg.name[i] for i in keep], position=msg.position[keep], velocity=msg.velocity[keep]
        )

    wrist_missing = rewrite(session, tmp_path / "three", joints=without_wrist)
    assert "no joint 'wrist'" in _error("detect", str(wrist_missing), "--arm", "planar4", *out)
    garbage = tmp_path / "garbage.bag"
    garbage.write_text("not a bag")
    assert "not a readable ROS bag" in _error("detect", str(garbage), *out)
    assert not (tmp_path / "c.ply").exists()
