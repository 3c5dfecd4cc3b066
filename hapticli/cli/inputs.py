"""Where contacts come from: a contacts file (PLY/CSV, '-' for CSV on stdin) or a recorded session.

A session (.mcap) is one more reader: contact detection with its defaults runs on it, exactly as
`hapticli detect` would.
"""

from __future__ import annotations

from hapticli.cli.common import progress
from hapticli.io.contacts import Contacts, clean_contacts, read_contacts


def load_contacts(path: str) -> Contacts:
    """Read and check the contacts that a command works on."""
    if path.lower().endswith(".mcap"):
        from hapticli.detection.batch import detect_contacts
        from hapticli.session.reader import load_session

        contacts = detect_contacts(load_session(path))
        progress(f"{path}: {len(contacts)} contacts detected")
    else:
        contacts = read_contacts(path)
    return clean_contacts(contacts, path)
