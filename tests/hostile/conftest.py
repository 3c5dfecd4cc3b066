"""Fixtures of the hostile-input tests: a session to attack, a directory that cannot be written."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from as_user import SAMPLE


@pytest.fixture
def session(tmp_path: Path) -> Path:
    """A copy of the shipped stairs session, to be attacked."""
    path = tmp_path / "stairs.mcap"
    shutil.copyfile(SAMPLE / "stairs.mcap", path)
    return path


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Path:
    """A directory nobody may create files in: mode 0555, or for root (whom modes do not stop) sysfs."""
    if os.geteuid() == 0:
        return Path("/sys")
    path = tmp_path / "read_only"
    path.mkdir()
    path.chmod(0o555)
    return path
