"""Fixtures of the hostile-input tests: sessions to attack, a directory that cannot be written."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from as_user import SAMPLE
from click.testing import CliRunner

from hapticli.cli.main import cli


@pytest.fixture
def session(tmp_path: Path) -> Path:
    """A copy of the shipped stairs session, to be attacked."""
    path = tmp_path / "stairs.mcap"
    shutil.copyfile(SAMPLE / "stairs.mcap", path)
    return path


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-contact lock-step session of the stairs as this tree's `hapticli record` writes it (with every
    CRC, which the shipped sample, written before them, lacks); recorded once per run, not to be changed."""
    path = tmp_path_factory.mktemp("recorded") / "session.mcap"
    result = CliRunner().invoke(cli, ["-q", "record", "--sim", "stairs", "--contacts", "2", "-o", str(path)])
    assert result.exit_code == 0, result.output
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
