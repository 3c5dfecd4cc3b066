"""A session with every topic, written once and read back by our reader, rosbags and mcap_ros2; `info`."""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.convert.converter import convert
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from hapticli import __version__
from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.session import schema
from hapticli.session.events import Event, decode_message, encode_message
from hapticli.session.reader import load_session, lost_frames, read_reference_mesh
from hapticli.session.writer import SessionWriter

N = 300  # IMU frames at 100 Hz
T0 = 1_700_000_000.25  # a wall-clock-like session start, s
JOINTS = ("shoulder", "elbow", "wrist", "finger")
STL = b"solid cube\nendsolid cube\n"


@dataclass
class Frame:
    """The fields of hapticli.samples.ImuSample that the writer reads."""

    t: float
    seq: int
    device_time_us: int
    orientation: np.ndarray
    linear_acceleration: np.ndarray
    gravity: np.ndarray
    angular_velocity: np.ndarray
    calibration: np.ndarray


@dataclass
class Written:
    path: Path
    frames: list[Frame]
    joint_t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    contacts: list[tuple[float, float, np.ndarray, np.ndarray, bool]]
    events: list[Event]
    counts: dict[str, int]
    arm_toml: str


def _frames(rng: np.random.Generator) -> list[Frame]:
    # Sequence numbers wrap at 2^16 and skip two frames (lost on the serial link) at index 100.
    seq = (65_500 + np.arange(N) + 2 * (np.arange(N) >= 100)) % 65_536
    frames = []
    for i in range(N):
        calibration = np.array([min(3, i // 100 + 1), 3, 2, i // 150])
        frames.append(
            Frame(
                t=T0 + 0.01 * i,
                seq=int(seq[i]),
                device_time_us=10_000 * i,
                orientation=Rotation.random(random_state=int(rng.integers(1 << 31))).as_quat(),
                linear_acceleration=rng.normal(0, 0.5, 3),
                gravity=rng.normal(0, 1, 3) + np.array([0, 0, 9.81]),
                angular_velocity=rng.normal(0, 0.2, 3),
                calibration=calibration,
            )
        )
    return frames


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Written:
    rng = np.random.default_rng(7)
    path = tmp_path_factory.mktemp("session") / "full.mcap"
    arm_toml = resources.files("hapticli.arms").joinpath("planar4.toml").read_text(encoding="utf-8")
    frames = _frames(rng)
    joint_t = T0 + 0.005 + 0.01 * np.arange(N)
    position = rng.uniform(-1, 1, (N, len(JOINTS)))
    velocity = rng.normal(0, 0.3, (N, len(JOINTS)))
    contacts = [(T0 + 0.5 + i, T0 + 0.8 + i, rng.normal(0, 0.1, 3), rng.normal(0, 1, 3), i == 1) for i in range(3)]
    events = [
        Event(T0 + 0.1, "plan", "start: 3 probes"),
        Event(T0 + 2.0, "unreachable", "probe 2: out of reach", {"ray": 2, "start": [0.1, 0.0, 0.2], "full": False}),
    ]
    metadata = {
        "arm": {"name": "planar4", "toml": arm_toml},
        "sensor": {"mount_rpy": "0 0 0"},
        "plan": {"kind": "grid", "probes": "3"},
        "sim": {"seed": "7"},
    }
    with SessionWriter(path, metadata) as w:
        w.write_tf(T0, [("base", "link0", [0, 0, 0.3], [0, 0, 0, 1])], static=True)
        for i, f in enumerate(frames):
            w.write_imu(f)
            w.write_joint_state(float(joint_t[i]), JOINTS, position[i], velocity[i])
            w.write_tf(
                float(joint_t[i]),
                [
                    ("link0", "link1", [0.16, 0, 0], [0, np.sin(0.1), 0, np.cos(0.1)]),
                    ("link1", "fingertip", [0.14, 0, 0], [0, 0, 0, 1]),
                ],
            )
        for c in contacts:
            w.write_ground_truth(*c)
        for e in events:
            w.write_event(e.t, e.kind, e.text, e.fields)
        w.attach_reference(STL)
        counts = w.counts
    return Written(path, frames, joint_t, position, velocity, contacts, events, counts, arm_toml)


def test_every_topic_is_written(written: Written) -> None:
    assert set(written.counts) == {t.name for t in schema.TOPICS}
    assert written.counts[schema.IMU.name] == N
    assert written.counts[schema.CALIBRATION.name] == 4  # on change only: frames 0, 100, 150, 200
    assert written.counts[schema.TF_STATIC.name] == 1


def test_channels_offer_rosbag2_qos_and_each_type_has_one_schema(written: Written, tmp_path: Path) -> None:
    """/tf_static transient-local (latched) as rosbag2 records tf2's static broadcaster, the rest volatile,
    all reliable; read by rosbags from the MCAP file and kept by its converter in a sqlite3 bag."""
    with open(written.path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert sorted(s.name for s in summary.schemas.values()) == sorted({t.msgtype for t in schema.TOPICS})
    db = tmp_path / "db"
    convert([written.path], db, "sqlite3", 8, None, "file", None, None, [], [], [], [])
    for path in (written.path, db):
        with AnyReader([path]) as reader:
            qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert set(qos) == {t.name for t in schema.TOPICS}
        for topic, (profile,) in qos.items():
            expected = QosDurability.TRANSIENT_LOCAL if topic == schema.TF_STATIC.name else QosDurability.VOLATILE
            assert profile.durability == expected and profile.reliability == QosReliability.RELIABLE, topic


def test_load_session_gives_back_what_was_written(written: Written) -> None:
    s = load_session(written.path, require=("imu", "joints", "ground_truth", "events"))
    f = written.frames
    # at wall-clock times a float's step (0.24 us) is coarser than a nanosecond: every time reads back exactly
    np.testing.assert_array_equal(s.imu.t, [x.t for x in f])
    np.testing.assert_array_equal(s.imu.orientation, [x.orientation for x in f])
    np.testing.assert_array_equal(s.imu.angular_velocity, [x.angular_velocity for x in f])
    np.testing.assert_array_equal(s.imu.linear_acceleration, [x.linear_acceleration for x in f])
    np.testing.assert_array_equal(s.imu.gravity, [x.gravity for x in f])
    np.testing.assert_array_equal(s.imu.calibration, [x.calibration for x in f])  # on-change, filled forward
    np.testing.assert_array_equal(s.imu.seq, [x.seq for x in f])
    assert s.lost_frames == 2
    assert s.joints.names == JOINTS
    np.testing.assert_array_equal(s.joints.t, written.joint_t)
    np.testing.assert_array_equal(s.joints.position, written.position)
    np.testing.assert_array_equal(s.joints.velocity, written.velocity)
    gt = s.ground_truth
    for i, (make, brk, point, normal, on_rim) in enumerate(written.contacts):
        assert (gt.t_make[i], gt.t_break[i], gt.on_rim[i]) == (make, brk, on_rim)
        np.testing.assert_array_equal(gt.point[i], point)
        np.testing.assert_allclose(gt.normal[i], normal / np.linalg.norm(normal), atol=1e-12)
    assert written.events == s.events
    assert s.metadata["hapticli"] == {"version": __version__}
    assert s.metadata["plan"] == {"kind": "grid", "probes": "3"}
    assert s.arm().name == "planar4" and [j.name for j in s.arm().joints] == list(JOINTS)
    assert s.reference_mesh == STL == read_reference_mesh(written.path)
    assert s.topics[schema.JOINT_STATES.name] == N


def test_rosbags_anyreader_reads_every_message(written: Written) -> None:
    counts: dict[str, int] = {}
    with AnyReader([written.path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {t.name: t.msgtype for t in schema.TOPICS}
        imu, joints, markers, logs = [], [], [], []
        for conn, timestamp, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == schema.IMU.name:
                assert timestamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                imu.append(msg)
            elif conn.topic == schema.JOINT_STATES.name:
                joints.append(msg)
            elif conn.topic == schema.GROUND_TRUTH.name:
                markers.append(msg)
            elif conn.topic == schema.EVENTS.name:
                logs.append(msg)
            elif conn.topic == schema.TF.name:
                assert [t.child_frame_id for t in msg.transforms] == ["link1", "fingertip"]
    assert counts == written.counts
    f = written.frames[123]
    m = imu[123]
    np.testing.assert_array_equal([m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w], f.orientation)
    np.testing.assert_allclose(
        [m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z],
        f.linear_acceleration + f.gravity,
        rtol=0,
        atol=1e-12,
    )
    np.testing.assert_array_equal(joints[45].position, written.position[45])
    assert list(joints[45].name) == list(JOINTS)
    assert markers[1].type == 0 and len(markers[1].points) == 2
    # a Log whose first line is the text people read, the fields on the next
    assert [(m.name, m.msg.split("\n")[0]) for m in logs] == [(e.kind, e.text) for e in written.events]
    assert logs[1].msg == 'probe 2: out of reach\n{"ray": 2, "start": [0.1, 0.0, 0.2], "full": false}'


def test_mcap_ros2_decoder_reads_every_message(written: Written) -> None:
    counts: dict[str, int] = {}
    imu_seq, gravity = [], []
    with open(written.path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for sch, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert channel.message_encoding == "cdr" and sch.encoding == "ros2msg"
            assert message.log_time == message.publish_time
            if channel.topic == schema.IMU.name:
                imu_seq.append(message.sequence)
                assert decoded.header.frame_id == schema.IMU_FRAME
            if channel.topic == schema.GRAVITY.name:
                gravity.append([decoded.vector.x, decoded.vector.y, decoded.vector.z])
            if channel.topic == schema.CALIBRATION.name:
                status = decoded.status[0]
                assert [kv.key for kv in status.values] == list(schema.CALIBRATION_KEYS)
        metadata = {m.name for m in reader.iter_metadata()}
    assert counts == written.counts
    assert imu_seq == [x.seq for x in written.frames]
    np.testing.assert_array_equal(gravity, [x.gravity for x in written.frames])
    assert metadata == {"hapticli", "arm", "sensor", "plan", "sim"}


def test_reader_decodes_as_mcap_ros2_does(written: Written, monkeypatch: pytest.MonkeyPatch) -> None:
    """Our schemas are decoded by session/cdr.py's fixed-layout readers (IMU, joint states) and the rosbags
    typestore (the rest); a file with other definitions of the same types goes to mcap_ros2's decoder,
    which follows the file's own. Both give the same session."""
    fast = load_session(written.path)
    monkeypatch.setattr("hapticli.session.mcap_file._OUR_TYPES", set())  # as if every definition were foreign
    dynamic = load_session(written.path)
    for part in ("joints", "imu", "ground_truth"):
        a, b = getattr(fast, part), getattr(dynamic, part)
        for name, value in vars(a).items():
            np.testing.assert_array_equal(np.asarray(value), np.asarray(getattr(b, name)), err_msg=f"{part}.{name}")
    assert fast.events == dynamic.events


def test_lost_frames_counts_gaps_across_the_wrap() -> None:
    assert lost_frames(np.array([65534, 65535, 0, 1])) == 0
    assert lost_frames(np.array([65534, 1, 2, 5])) == 4
    # frames whose stamps sort slightly out of order are not 65535 lost frames
    assert lost_frames(np.array([10, 12, 11, 13])) == 0
    assert lost_frames(np.array([65535, 1, 0, 3])) == 1
    assert lost_frames(np.array([7, 7, 8])) == 0  # a repeat is not a loss
    assert lost_frames(np.array([3])) == 0


def test_seconds_read_back_as_the_floats_written() -> None:
    # ns / 1e9 rounds twice and misses about one wall-clock time in fifteen by one step
    t = T0 + np.random.default_rng(3).uniform(0, 1e5, 20_000)
    ns = [schema.to_ns(x) for x in t]
    assert [schema.to_seconds(n) for n in ns] == t.tolist()
    np.testing.assert_array_equal(schema.to_seconds(np.array(ns, np.int64)), t)


def test_missing_topic_names_it(tmp_path: Path) -> None:
    path = tmp_path / "joints_only.mcap"
    with SessionWriter(path, {}) as w:
        w.write_joint_state(1.0, ["a"], [0.0], [0.0])
    with pytest.raises(InputError, match="/fingertip/imu"):
        load_session(path)
    s = load_session(path, require=("joints",))
    assert s.imu is None and s.ground_truth is None and s.lost_frames is None
    assert s.joints.position.shape == (1, 1)


def test_info_lists_topics_rates_lost_frames_and_metadata(written: Written) -> None:
    result = CliRunner().invoke(cli, ["info", str(written.path)])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    imu_line = next(line for line in lines if line.startswith("/fingertip/imu "))
    assert imu_line.split() == ["/fingertip/imu", "sensor_msgs/msg/Imu", str(N), "100.00"]
    assert any(line.startswith("lost frames 2 of 302 IMU frames") for line in lines)
    assert f"  hapticli.version = {__version__}" in lines
    assert any(line.startswith("  arm.toml = <") for line in lines)  # long text shown by its size
    assert any(line.split()[:2] == ["reference.stl", "model/stl"] for line in lines)

    result = CliRunner().invoke(cli, ["info", "--json", str(written.path)])
    assert result.exit_code == 0, result.output
    d = json.loads(result.stdout)
    assert {t["topic"]: t["count"] for t in d["topics"]} == written.counts
    assert d["lost_frames"] == 2 and d["metadata"]["arm"]["toml"] == written.arm_toml
    assert d["duration"] == pytest.approx(written.joint_t[-1] - T0, abs=1e-6)  # first IMU .. last joints


def test_info_writes_the_reference_mesh(written: Written, tmp_path: Path) -> None:
    out = tmp_path / "ref.stl"
    result = CliRunner().invoke(cli, ["info", str(written.path), "--reference", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == STL


def _cli_error(args: list[str]) -> str:
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_bad_inputs_give_one_line_errors(written: Written, tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("this is not a recording\n")
    assert "not an MCAP file" in _cli_error(["info", str(text)])
    assert "not an MCAP file" in _cli_error(["recover", str(text), "-o", str(tmp_path / "x.mcap")])
    assert not (tmp_path / "x.mcap").exists()

    cut = tmp_path / "cut.mcap"
    data = written.path.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    message = _cli_error(["info", str(cut)])
    assert "truncated" in message and "hapticli recover" in message
    with pytest.raises(InputError, match="hapticli recover"):
        load_session(cut)

    assert "cannot read" in _cli_error(["info", str(tmp_path / "missing.mcap")])

    joints_only = tmp_path / "joints_only.mcap"
    with SessionWriter(joints_only, {}) as w:
        w.write_joint_state(1.0, ["a"], [0.0], [0.0])
    message = _cli_error(["info", "--require", "imu,joints", str(joints_only)])
    assert "/fingertip/imu" in message
    assert "unknown parts" in _cli_error(["info", "--require", "imu,camera", str(joints_only)])


def test_writes_from_several_threads_all_land(tmp_path: Path) -> None:
    """The recorder writes joints, IMU frames and events from different threads into one writer."""
    path = tmp_path / "threads.mcap"
    frames = _frames(np.random.default_rng(3))
    with SessionWriter(path, {}, flush_period=0.01) as w:

        def imu() -> None:
            for f in frames:
                w.write_imu(f)

        def joints() -> None:
            for i in range(N):
                w.write_joint_state(T0 + 0.01 * i, JOINTS, np.full(4, i), np.zeros(4))

        def events() -> None:
            for i in range(50):
                w.write_event(T0 + i, "probe", f"probe {i}")

        threads = [threading.Thread(target=f) for f in (imu, joints, events)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    s = load_session(path, require=("imu", "joints", "events"))
    np.testing.assert_array_equal(s.imu.seq, [f.seq for f in frames])
    np.testing.assert_array_equal(s.imu.gravity, [f.gravity for f in frames])
    np.testing.assert_array_equal(s.joints.position[:, 0], np.arange(N))
    assert [e.text for e in s.events] == [f"probe {i}" for i in range(50)]


def test_fixed_layout_encoders_write_what_mcap_ros2_writes() -> None:
    """session/cdr.py against mcap_ros2's encoder from the message definitions: the same bytes for every
    frame_id and name length (each shifts the alignment of what follows by one to seven bytes)."""
    from mcap_ros2._dynamic import serialize_dynamic

    from hapticli.session import cdr

    def reference(msgtype: str):
        return serialize_dynamic(msgtype, schema.msgdef(msgtype))[msgtype]

    imu, vec, joints, tf = (
        reference(t)
        for t in (
            schema.IMU.msgtype,
            schema.LINEAR_ACCELERATION.msgtype,
            schema.JOINT_STATES.msgtype,
            schema.TF.msgtype,
        )
    )
    rng = np.random.default_rng(11)
    xyz = lambda v: dict(zip("xyz", map(float, v), strict=True))  # noqa: E731
    for n in range(9):
        ns = int(rng.integers(0, 2**60))  # builtin_interfaces/Time: i32 seconds
        frame = "f" * n
        header = {"stamp": schema.stamp(ns), "frame_id": frame}
        q, w, a = rng.normal(size=4), rng.normal(size=3), rng.normal(size=3)
        assert cdr.imu(ns, frame, q, w, a) == imu(
            {
                "header": header,
                "orientation": dict(zip("xyzw", map(float, q), strict=True)),
                "orientation_covariance": [0.0] * 9,
                "angular_velocity": xyz(w),
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": xyz(a),
                "linear_acceleration_covariance": [0.0] * 9,
            }
        )
        assert cdr.vector3_stamped(ns, frame, a) == vec({"header": header, "vector": xyz(a)})
        # and read back: the readers invert the encoders at every alignment
        stamp = cdr.Time(*schema.stamp(ns).values())
        back = cdr.read_imu(cdr.imu(ns, frame, q, w, a))
        assert back.header == (stamp, frame) and back.orientation == tuple(q)
        assert back.angular_velocity == tuple(w) and back.linear_acceleration == tuple(a)
        assert cdr.read_vector3_stamped(cdr.vector3_stamped(ns, frame, a)) == ((stamp, frame), tuple(a))
        names = ["j" * (k + n) for k in range(1, 5)]
        pos, vel = rng.normal(size=4), rng.normal(size=4)
        assert cdr.joint_state(ns, names, pos, vel) == joints(
            {
                "header": {"stamp": schema.stamp(ns), "frame_id": ""},
                "name": names,
                "position": pos.tolist(),
                "velocity": vel.tolist(),
                "effort": [],
            }
        )
        assert cdr.read_joint_state(cdr.joint_state(ns, names, pos, vel)) == (
            (stamp, ""),
            tuple(names),
            tuple(pos),
            tuple(vel),
        )
        transforms = [("b" * n, "c" * k, rng.normal(size=3), rng.normal(size=4)) for k in range(1, 4)]
        assert cdr.tf_message(ns, transforms) == tf(
            {
                "transforms": [
                    {
                        "header": {"stamp": schema.stamp(ns), "frame_id": parent},
                        "child_frame_id": child,
                        "transform": {"translation": xyz(p), "rotation": dict(zip("xyzw", map(float, r), strict=True))},
                    }
                    for parent, child, p, r in transforms
                ]
            }
        )


def test_event_fields_are_plain_json_and_other_tools_logs_read_as_text() -> None:
    msg = encode_message("ray 1: made\nafter 3 mm", {"at": np.float64(1.5), "pad": np.eye(2), "tilt": math.nan})
    assert msg == 'ray 1: made after 3 mm\n{"at": 1.5, "pad": [[1.0, 0.0], [0.0, 1.0]], "tilt": null}'
    assert decode_message(msg) == ("ray 1: made after 3 mm", {"at": 1.5, "pad": [[1.0, 0.0], [0.0, 1.0]], "tilt": None})
    assert decode_message("plain line") == ("plain line", {})
    for foreign in ("two\nlines", "a list\n[1, 2]", "broken\n{not json"):
        assert decode_message(foreign) == (foreign, {})
    with pytest.raises(TypeError, match="not a number"):
        encode_message("x", {"what": object()})


def test_two_files_with_other_types_under_one_schema_id_decode_each_their_own(tmp_path: Path) -> None:
    """mcap_ros2's decoder factory caches decoders by schema id, and schema ids are per file: each open
    recording has its own factories, so a second file's schema 1 is not decoded as the first file's."""
    from mcap_ros2.writer import Writer as Ros2Writer

    from hapticli.session.recording import open_recording

    written = {
        "text.mcap": ("std_msgs/msg/String", "string data", "hello"),
        "int.mcap": ("std_msgs/msg/Int32", "int32 data", 42),
    }
    for name, (msgtype, msgdef, value) in written.items():
        with open(tmp_path / name, "wb") as f:
            writer = Ros2Writer(f)
            registered = writer.register_msgdef(msgtype, msgdef)
            writer.write_message("/value", registered, {"data": value}, log_time=1, publish_time=1)
            writer.finish()
    for name, (_, _, value) in written.items():
        with open_recording(tmp_path / name) as rec:
            assert [m.msg.data for m in rec.messages(["/value"])] == [value]
