"""`hapticli export SESSION -o results.mcap`: contacts, mesh and the detector's channels for Foxglove."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import click

from hapticli.cli.common import handle_errors, progress
from hapticli.cli.options import InputFile, file_metavar
from hapticli.cli.recording import recording_choice, recording_options
from hapticli.io.atomic import atomic_output
from hapticli.io.outputs import CONTACT_SUFFIXES, MESH_SUFFIXES, SESSION_SUFFIXES, Output, check_outputs

LAYOUT = "session_results.json"  # in hapticli/layouts/


@click.command("export")
@click.argument("session", type=InputFile("a recording", path_type=Path))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(path_type=Path),
    metavar=file_metavar("RESULTS", SESSION_SUFFIXES),
    help="Results file.",
)
@click.option(
    "--contacts",
    "contacts_path",
    type=click.Path(dir_okay=False, path_type=Path),
    metavar=file_metavar("CONTACTS", CONTACT_SUFFIXES),
    help="Contacts file (PLY/CSV, metres, base frame) to show instead of those detected in SESSION.",
)
@click.option(
    "--mesh",
    "mesh_path",
    type=InputFile("a mesh", dir_okay=False, path_type=Path),
    metavar=file_metavar("MESH", MESH_SUFFIXES),
    help="Reconstructed mesh (STL, PLY, OBJ, GLB; metres, base frame) to show as a triangle list.",
)
@click.option(
    "--layout",
    "layout_out",
    type=click.Path(path_type=Path),
    metavar="LAYOUT.json",
    help="Also write the Foxglove layout that shows SESSION and the results together (.json).",
)
@recording_options
@handle_errors
def cmd(
    session: Path,
    output: Path,
    contacts_path: Path | None,
    mesh_path: Path | None,
    layout_out: Path | None,
    arm_name: str | None,
    imu_topic: str | None,
    joints_topic: str,
    gravity: str,
) -> None:
    """Write SESSION's results as a ROS 2 MCAP file: contacts (arrows along the normals and a point cloud
    with normals), the mesh (a TRIANGLE_LIST marker) and the detector's channels with their thresholds, all
    in the session's base frame and on its clock. Open SESSION and OUTPUT together in Foxglove with the
    layout hapticli ships (--layout writes it)."""
    from hapticli.detection.batch import detect_session
    from hapticli.io.contacts import read_contacts
    from hapticli.io.meshes import load_mesh
    from hapticli.session.export import DetectorTrace, write_results
    from hapticli.session.reader import load_session

    check_outputs(
        [Output("-o", output, SESSION_SUFFIXES), Output("--layout", layout_out, (".json",))],
        [session, contacts_path, mesh_path, arm_name],
    )
    choice = recording_choice(arm_name, imu_topic, joints_topic, gravity)
    mesh = load_mesh(mesh_path) if mesh_path is not None else None
    s = load_session(session, require=("imu", "joints"), choice=choice.topics)
    detection = detect_session(s, arm=choice.arm)
    contacts = detection.contacts
    if contacts_path is not None:
        contacts = read_contacts(contacts_path)
    ch = detection.channels
    trace = DetectorTrace(
        ch.t, ch.contact_accel, ch.tilt, detection.thresholds.accel_make, detection.thresholds.tilt_make
    )
    with atomic_output(output) as tmp:
        write_results(tmp, min(s.imu.t[0], s.joints.t[0]), contacts, mesh, trace)
    if layout_out is not None:
        with (
            atomic_output(layout_out) as tmp,
            resources.as_file(resources.files("hapticli") / "layouts" / LAYOUT) as src,
        ):
            shutil.copyfile(src, tmp)
    mesh_text = f", mesh of {len(mesh.faces)} triangles" if mesh is not None else ""
    progress(f"{output}: {len(contacts)} contacts{mesh_text}, detector channels of {len(ch.t)} samples")
