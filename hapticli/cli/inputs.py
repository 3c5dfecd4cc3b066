"""Where contacts come from: a contacts file (PLY/CSV), or '-' for CSV on stdin."""

from __future__ import annotations

from hapticli.io.contacts import Contacts, clean_contacts, read_contacts


def load_contacts(path: str) -> Contacts:
    """Read and check the contacts that a command works on."""
    return clean_contacts(read_contacts(path), path)
