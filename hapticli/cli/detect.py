"""`hapticli detect SESSION -o contacts.ply`: contact events and oriented contacts from a recording."""

from __future__ import annotations

import logging
import math

import click

from hapticli.cli.common import handle_errors, progress
from hapticli.cli.options import InputFile, file_metavar
from hapticli.cli.recording import recording_choice, recording_options
from hapticli.io.outputs import CONTACT_SUFFIXES, FIGURE_SUFFIXES, Output, check_outputs

log = logging.getLogger(__name__)


def _radians(value: float | None) -> float | None:
    return None if value is None else math.radians(value)


@click.command("detect")
@click.argument("session", type=InputFile("a recording"))
@click.option(
    "-o",
    "--output",
    type=click.Path(),
    default="-",
    show_default=True,
    metavar=file_metavar("CONTACTS", CONTACT_SUFFIXES, stream=True),
    help="Contacts file: .ply (x y z nx ny nz t confidence), .csv, or - for CSV on stdout.",
)
@click.option(
    "--accel-threshold",
    type=float,
    metavar="M/S2",
    help="Make on contact acceleration above this (default: from the session's free-air noise).",
)
@click.option("--tilt-make", type=float, metavar="DEG", help="Make on tilt above this (default: from noise).")
@click.option("--tilt-break", type=float, metavar="DEG", help="Break below this tilt (default: from noise).")
@click.option("--min-duration", type=float, metavar="S", help="Shortest real contact (default 0.08 s).")
@click.option("--break-hold", type=float, metavar="S", help="Release must last this long (default 0.03 s).")
@click.option(
    "--min-confidence",
    type=float,
    metavar="C",
    default=0.0,
    show_default=True,
    help="Drop contacts below this confidence (0..1).",
)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(),
    metavar=file_metavar("FIG", FIGURE_SUFFIXES),
    help="Also draw both channels with the make/break instants (paper Fig. 6).",
)
@recording_options
@handle_errors
def cmd(
    session: str,
    arm_name: str | None,
    imu_topic: str | None,
    joints_topic: str,
    gravity: str,
    output: str,
    accel_threshold: float | None,
    tilt_make: float | None,
    tilt_break: float | None,
    min_duration: float | None,
    break_hold: float | None,
    min_confidence: float,
    plot_path: str | None,
) -> None:
    """Detect contacts in SESSION and write them as an oriented point cloud.

    SESSION: a hapticli session, or any recording with a sensor_msgs/Imu and sensor_msgs/JointState (MCAP,
    a ROS 2 bag directory or its .db3, a ROS 1 .bag); give --arm for one without hapticli's metadata.
    """
    from hapticli.detection.batch import detect_session
    from hapticli.io.contacts import write_contacts
    from hapticli.session.reader import load_session

    check_outputs(
        [Output("-o", output, CONTACT_SUFFIXES, stream=True), Output("--plot", plot_path, FIGURE_SUFFIXES)],
        [session, arm_name],
    )
    choice = recording_choice(arm_name, imu_topic, joints_topic, gravity)
    s = load_session(session, require=("imu", "joints"), choice=choice.topics)
    overrides = {
        "accel_make": accel_threshold,
        "tilt_make": _radians(tilt_make),
        "tilt_break": _radians(tilt_break),
        "min_duration": min_duration,
        "break_hold": break_hold,
    }
    detection = detect_session(s, overrides, min_confidence, choice.arm)
    contacts = detection.contacts
    if len(contacts) == 0:
        log.warning(
            "%s: no contact detected (%d make event(s) rejected); writing an empty file",
            session,
            len(detection.intervals),
        )
    write_contacts(output, contacts)
    if plot_path is not None:
        from hapticli.plots.signals import plot_detection  # matplotlib only when asked for

        truth = s.ground_truth.t_make if s.ground_truth is not None else None
        plot_detection(detection, plot_path, truth)
    progress(f"{session}: {len(contacts)} contact(s)" + ("" if output == "-" else f" -> {output}"))
