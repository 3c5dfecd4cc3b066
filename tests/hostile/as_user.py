"""The command line as a user meets it, for the hostile-input tests.

`cli` runs a command in this process (fast); `command` runs it as its own process, for what only a process
shows: signals, resource limits, two commands at once. Both give the exit code and stderr, and `one_error`
checks what every refusal must look like: one `error: ...` line, no traceback.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from click.testing import CliRunner

import hapticli
from hapticli.cli.main import cli as hapticli_cli

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "sample_data"
ENV = {**os.environ, "PYTHONPATH": str(Path(hapticli.__file__).parents[1])}


@dataclass
class Outcome:
    code: int
    stdout: str
    stderr: str


def cli(*args: object) -> Outcome:
    result = CliRunner().invoke(hapticli_cli, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        import traceback

        stderr = "".join(traceback.format_exception(result.exception)) + result.stderr
        return Outcome(1, result.stdout, stderr)
    return Outcome(result.exit_code, result.stdout, result.stderr)


def command(*args: object, **popen) -> subprocess.Popen:
    """`python -m hapticli ARGS` as its own process (stdout and stderr as text pipes)."""
    return subprocess.Popen(
        [sys.executable, "-m", "hapticli", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENV,
        **popen,
    )


def finished(process: subprocess.Popen, timeout: float = 300) -> Outcome:
    stdout, stderr = process.communicate(timeout=timeout)
    return Outcome(process.returncode, stdout, stderr)


def one_error(outcome: Outcome, *words: str, code: int = 2) -> str:
    """The refusal every bad input gets: exit `code`, exactly one `error:` line naming `words`, no traceback."""
    assert "Traceback" not in outcome.stderr, outcome.stderr
    errors = [line for line in outcome.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, outcome.stderr
    assert outcome.code == code, (outcome.code, outcome.stderr)
    for word in words:
        assert word in errors[0], errors[0]
    return errors[0]


def hidden_files(directory: Path) -> list[str]:
    """Temporary files an interrupted writer could have left (.NAME.*.part and the like)."""
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


def no_space(limit: int) -> Callable[[], None]:
    """For a child process (preexec_fn): its files cannot grow past `limit` bytes, so that writes fail as on
    a full disk (EFBIG, the same OSError path as ENOSPC)."""

    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return limit_files
