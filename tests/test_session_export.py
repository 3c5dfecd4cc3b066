"""`hapticli export` (issue 15): results that ROS tools and Foxglove read back, and a shipped layout whose
every topic is in the export or the session."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner, Result
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from hapticli.cli.main import cli
from hapticli.io.contacts import read_contacts
from hapticli.session.export import TOPICS


def run(*args: str) -> Result:
    return CliRunner().invoke(cli, list(args))


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("export")
    paths = {k: d / v for k, v in [("session", "s.mcap"), ("contacts", "c.ply"), ("mesh", "m.stl")]}
    paths |= {"results": d / "results.mcap", "layout": d / "layout.json"}
    for args in (
        ["-q", "record", "--sim", "stairs", "--contacts", "3", "-o", paths["session"]],
        ["detect", paths["session"], "-o", paths["contacts"]],
        ["reconstruct", paths["contacts"], "--depth", "0.08", "--resolution", "48", "-o", paths["mesh"]],
        ["export", paths["session"], "--mesh", paths["mesh"], "-o", paths["results"], "--layout", paths["layout"]],
    ):
        result = run(*map(str, args))
        assert result.exit_code == 0, (args, result.output)
    return paths


def test_rosbags_reads_back_every_message(exported: dict[str, Path]) -> None:
    contacts = read_contacts(exported["contacts"])
    mesh = trimesh.load(exported["mesh"])
    seen: dict[str, list] = {}
    with AnyReader([exported["results"]], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn, _, raw in reader.messages():
            seen.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert set(seen) == {t.name for t in TOPICS}
    arrows = [m.markers[0] for m in seen["/hapticli/contacts"]]
    assert len(arrows) == len(contacts) == 3 and all(a.type == 0 and a.header.frame_id == "base" for a in arrows)
    starts = np.array([[a.points[0].x, a.points[0].y, a.points[0].z] for a in arrows])
    ends = np.array([[a.points[1].x, a.points[1].y, a.points[1].z] for a in arrows])
    np.testing.assert_allclose(starts, contacts.points, atol=1e-9)
    np.testing.assert_allclose((ends - starts) / 0.02, contacts.normals, atol=1e-6)
    (cloud,) = seen["/hapticli/contact_cloud"]
    names = [f.name for f in cloud.fields]
    assert names[:6] == ["x", "y", "z", "normal_x", "normal_y", "normal_z"] and cloud.width == 3
    rows = np.frombuffer(cloud.data.tobytes(), "<f4").reshape(3, len(names))
    np.testing.assert_allclose(rows[:, :6], np.column_stack([contacts.points, contacts.normals]), atol=1e-6)
    (marker,) = seen["/hapticli/mesh"]
    assert marker.type == 11 and marker.header.frame_id == "base"  # TRIANGLE_LIST
    triangles = np.array([[p.x, p.y, p.z] for p in marker.points])
    np.testing.assert_allclose(triangles, mesh.vertices[mesh.faces].reshape(-1, 3), atol=1e-9)
    assert len(seen["/hapticli/detector/tilt"]) == len(seen["/hapticli/detector/contact_acceleration"]) > 100


def test_mcap_ros2_decodes_every_message(exported: dict[str, Path]) -> None:
    counts: dict[str, int] = {}
    with open(exported["results"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/hapticli/detector/accel_make":
                assert decoded.data > 0
    assert set(counts) == {t.name for t in TOPICS} and counts["/hapticli/contacts"] == 3


def _layout_topics(layout: dict) -> set[str]:
    topics = set()
    for panel_id, config in layout["configById"].items():
        topics |= set(config.get("topics", {}))
        topics |= {p["value"].split(".")[0] for p in config.get("paths", [])}
        if "topicToRender" in config:
            topics.add(config["topicToRender"])
        assert panel_id.split("!")[0] in ("3D", "Plot", "RosOut")
    return topics


def _leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else [*_leaves(node["first"]), *_leaves(node["second"])]


def test_the_layout_names_only_topics_of_the_export_or_the_session(exported: dict[str, Path]) -> None:
    shipped = json.loads(resources.files("hapticli").joinpath("layouts", "session_results.json").read_text())
    assert json.loads(exported["layout"].read_text()) == shipped
    assert sorted(_leaves(shipped["layout"])) == sorted(shipped["configById"])
    available = set()
    for path in (exported["session"], exported["results"]):
        with open(path, "rb") as f:
            available |= {c.topic for c in make_reader(f).get_summary().channels.values()}
    named = _layout_topics(shipped)
    assert {"/hapticli/mesh", "/hapticli/contacts", "/hapticli/detector/tilt"} <= named
    assert named <= available, named - available


def test_export_takes_a_contacts_file_and_refuses_bad_outputs(exported: dict[str, Path], tmp_path: Path) -> None:
    contacts = read_contacts(exported["contacts"]).subset(np.array([0]))
    one = tmp_path / "one.csv"
    row = ",".join(f"{v:.9g}" for v in [*contacts.points[0], *contacts.normals[0]])
    one.write_text(f"x,y,z,nx,ny,nz\n{row}\n")
    out = tmp_path / "r.mcap"
    assert run("export", str(exported["session"]), "--contacts", str(one), "-o", str(out)).exit_code == 0
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = {topics[k]: v for k, v in summary.statistics.channel_message_counts.items()}
    assert counts["/hapticli/contacts"] == 1 and "/hapticli/mesh" not in counts
    for output, message in ((exported["session"], "is the input"), (tmp_path / "r.json", "(use .mcap)")):
        result = run("export", str(exported["session"]), "-o", str(output))
        assert result.exit_code == 2 and message in result.stderr and result.stderr.count("\n") == 1
