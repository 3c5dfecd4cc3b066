"""session/columns.py: a topic's fixed-layout messages decoded at once give what the per-message readers
give, and a topic that leaves its layout anywhere is not decoded as columns."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.session import cdr
from hapticli.session.columns import decode_columns
from hapticli.session.schema import stamp_ns

N = 50
T0 = 1_700_000_000_250_000_000  # ns
JOINTS = ("shoulder", "elbow", "wrist", "finger")


def _imu(rng: np.random.Generator) -> list[bytes]:
    return [
        cdr.imu(T0 + 10_000_000 * i, "fingertip", rng.normal(size=4), rng.normal(size=3), rng.normal(size=3))
        for i in range(N)
    ]


def _joints(rng: np.random.Generator, names: tuple[str, ...] = JOINTS) -> list[bytes]:
    return [
        cdr.joint_state(T0 + 5_000_000 * i, names, rng.normal(size=len(names)), rng.normal(size=len(names)))
        for i in range(N)
    ]


def _columns(msgtype: str, payloads: list[bytes]):
    return decode_columns(msgtype, payloads, list(range(N)), [T0 + i for i in range(N)])


def test_imu_columns_are_the_per_message_readers_values() -> None:
    payloads = _imu(np.random.default_rng(1))
    c = _columns("sensor_msgs/msg/Imu", payloads)
    assert c is not None
    one = [cdr.read_imu(p) for p in payloads]
    np.testing.assert_array_equal(c.stamp_ns, [stamp_ns(m.header.stamp) for m in one])
    np.testing.assert_array_equal(c.values["orientation"], [list(m.orientation) for m in one])
    np.testing.assert_array_equal(c.values["angular_velocity"], [list(m.angular_velocity) for m in one])
    np.testing.assert_array_equal(c.values["linear_acceleration"], [list(m.linear_acceleration) for m in one])
    np.testing.assert_array_equal(c.sequence, np.arange(N))


def test_vector_and_joint_state_columns_are_the_per_message_readers_values() -> None:
    rng = np.random.default_rng(2)
    vectors = [cdr.vector3_stamped(T0 + 7 * i, "fingertip", rng.normal(size=3)) for i in range(N)]
    c = _columns("geometry_msgs/msg/Vector3Stamped", vectors)
    assert c is not None
    np.testing.assert_array_equal(c.values["vector"], [list(cdr.read_vector3_stamped(p).vector) for p in vectors])
    joints = _joints(rng)
    c = _columns("sensor_msgs/msg/JointState", joints)
    assert c is not None and c.names == JOINTS
    one = [cdr.read_joint_state(p) for p in joints]
    np.testing.assert_array_equal(c.values["position"], [m.position for m in one])
    np.testing.assert_array_equal(c.values["velocity"], [m.velocity for m in one])
    np.testing.assert_array_equal(c.stamp_ns, [stamp_ns(m.header.stamp) for m in one])


def test_a_message_out_of_layout_leaves_the_topic_to_the_per_message_readers() -> None:
    rng = np.random.default_rng(3)
    joints = _joints(rng)
    renamed = joints[:10] + _joints(rng, ("shoulder", "elbow", "wrist", "fingeR"))[10:11] + joints[11:]
    assert _columns("sensor_msgs/msg/JointState", renamed) is None  # same length, one name differs
    fewer = joints[:10] + _joints(rng, JOINTS[:3])[10:11] + joints[11:]
    assert _columns("sensor_msgs/msg/JointState", fewer) is None  # another length
    imu = _imu(rng)
    other_frame = [*imu[:20], cdr.imu(T0, "fingertiq", [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]), *imu[21:]]
    assert _columns("sensor_msgs/msg/Imu", other_frame) is None
    big_endian = [b"\x00\x00" + p[2:] for p in imu]
    assert _columns("sensor_msgs/msg/Imu", big_endian) is None
    assert _columns("sensor_msgs/msg/Imu", [p[:-8] for p in imu]) is None  # shorter than its layout
    assert _columns("tf2_msgs/msg/TFMessage", imu) is None  # no fixed layout known


@pytest.mark.parametrize("byte", [12, 16, 26])  # frame_id length, its first byte, the padding after it
def test_a_changed_structural_byte_is_never_read_as_a_value(byte: int) -> None:
    imu = _imu(np.random.default_rng(4))
    damaged = bytearray(imu[30])
    damaged[byte] ^= 0x01
    assert _columns("sensor_msgs/msg/Imu", [*imu[:30], bytes(damaged), *imu[31:]]) is None


def test_joint_states_that_name_no_joints_are_one_error(tmp_path) -> None:
    from hapticli.errors import InputError
    from hapticli.session.reader import load_session
    from hapticli.session.writer import SessionWriter

    path = tmp_path / "empty_joints.mcap"
    with SessionWriter(path, {}) as w:
        for i in range(3):
            w.write_joint_state(1.0 + 0.01 * i, (), [], [])
    with pytest.raises(InputError, match="the joint states name no joints"):
        load_session(path, require=("joints",))
