"""The one-line notice when numba compiles (the first run in a checkout is otherwise silent for tens of
seconds), in a fresh process: numba is not imported when the notice is armed, as in a command's run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import hapticli
from hapticli.cli.kernels import NOTICE

PROBE = """
import sys
from hapticli.cli.kernels import announce_kernel_compilation
announce_kernel_compilation()
assert "numba" not in sys.modules
import numba
print(numba.njit(lambda x: x + 1)(1), numba.njit(lambda x: x + 2)(1))
"""


def _probe(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(Path(hapticli.__file__).parents[1])}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)


def test_the_first_compilation_prints_the_notice_once() -> None:
    result = _probe(PROBE)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["2", "3"]
    assert result.stderr.splitlines() == [NOTICE]


def test_no_notice_without_a_compilation() -> None:
    result = _probe(PROBE.replace("print(numba.njit(lambda x: x + 1)(1), numba.njit(lambda x: x + 2)(1))", ""))
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
