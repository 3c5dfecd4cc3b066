"""What the hostile tests share: a short recorded session to damage (recorded once per run)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from hapticli.cli.main import cli


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-contact lock-step session of the stairs, as `hapticli record` writes it."""
    path = tmp_path_factory.mktemp("recorded") / "session.mcap"
    result = CliRunner().invoke(cli, ["-q", "record", "--sim", "stairs", "--contacts", "2", "-o", str(path)])
    assert result.exit_code == 0, result.output
    return path
