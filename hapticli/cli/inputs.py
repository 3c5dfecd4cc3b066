"""Where contacts come from: a contacts file (PLY/CSV, '-' for CSV on stdin) or a recorded session.

A recording (a session .mcap, a ROS bag) is one more reader: contact detection with its defaults runs on
it, exactly as `hapticli detect` would.
"""

from __future__ import annotations

from hapticli.cli.common import progress
from hapticli.cli.recording import RecordingChoice
from hapticli.io.contacts import Contacts, clean_contacts, read_contacts
from hapticli.session.choice import TopicChoice
from hapticli.session.recording import is_recording_path


def load_contacts(path: str, recording: RecordingChoice | None = None) -> Contacts:
    """Read and check the contacts that a command works on (`recording`: how to read a recording)."""
    if path != "-" and is_recording_path(path):
        from hapticli.detection.batch import detect_contacts
        from hapticli.session.reader import load_session

        choice = recording or RecordingChoice(None, TopicChoice())
        contacts = detect_contacts(load_session(path, choice=choice.topics), arm=choice.arm)
        progress(f"{path}: {len(contacts)} contacts detected")
    else:
        contacts = read_contacts(path)
    return clean_contacts(contacts, path)
