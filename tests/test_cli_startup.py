"""`--version`, `--help`, every `COMMAND --help` and shell completion import click and light hapticli
modules only: the numerical stack loads when a command runs (structural checks, in a fresh process each;
the times are benchmarks/startup.py's)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import hapticli
from hapticli.cli.main import COMMANDS

HEAVY = (
    "numpy",
    "scipy",
    "trimesh",
    "numba",
    "mcap",
    "matplotlib",
    "skimage",
    "dask",
    "canopen",
    "can",
    "serial",
    "psutil",
    "shapely",
    "manifold3d",
    "yourdfpy",
)

# runs `hapticli ARGS` as the console script does, then reports the top-level packages it imported
PROBE = """
import json, sys
args, report = sys.argv[1:-1], sys.argv[-1]
sys.argv = ["hapticli", *args]
from hapticli.cli.main import main
try:
    main()
except SystemExit:
    pass
with open(report, "w") as f:
    json.dump(sorted({name.split(".")[0] for name in sys.modules}), f)
"""


def _run(tmp_path: Path, args: list[str], env: dict[str, str] | None = None) -> tuple[str, set[str]]:
    report = tmp_path / "modules.json"
    result = subprocess.run(
        [sys.executable, "-c", PROBE, *args, str(report)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(hapticli.__file__).parents[1]), **(env or {})},
        timeout=60,
    )
    assert "Traceback" not in result.stderr, result.stderr
    return result.stdout, set(json.loads(report.read_text()))


HELP = [["--version"], ["--help"], *([name, "--help"] for name in COMMANDS)]


@pytest.mark.parametrize("args", HELP, ids=" ".join)
def test_help_imports_no_heavy_module(tmp_path: Path, args: list[str]) -> None:
    out, modules = _run(tmp_path, args)
    assert "Usage:" in out or "version" in out
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


COMPLETIONS = [
    ("hapticli ", 1, "reconstruct"),  # command names
    ("hapticli reconstruct --ker", 2, "--kernel"),  # a command's options
    ("hapticli reconstruct x.ply --kernel ", 4, "matern52"),  # a choice's values
    ("hapticli detect --gravity inc", 3, "included"),
]


@pytest.mark.parametrize(("words", "cword", "expected"), COMPLETIONS, ids=[c[0] for c in COMPLETIONS])
def test_shell_completion_imports_no_heavy_module(tmp_path: Path, words: str, cword: int, expected: str) -> None:
    env = {"_HAPTICLI_COMPLETE": "bash_complete", "COMP_WORDS": words, "COMP_CWORD": str(cword)}
    out, modules = _run(tmp_path, [], env)
    assert f"plain,{expected}" in out.splitlines(), out  # bash_complete's lines: type,value
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


def test_a_command_that_runs_does_load_its_stack(tmp_path: Path) -> None:
    """The probe sees the heavy stack when it is there: `reconstruct` of a missing file gets as far as
    the reader."""
    _, modules = _run(tmp_path, ["reconstruct", str(tmp_path / "none.ply"), "-o", str(tmp_path / "m.stl")])
    assert "numpy" in modules


def test_reconstructing_a_contacts_file_reads_no_recording_stack(tmp_path: Path) -> None:
    """`reconstruct contacts.ply` (a study's or a benchmark's every run) loads neither rosbags nor mcap nor
    the evaluation: they serve recordings and the --contour figure's reference."""
    import numpy as np

    from hapticli.io.contacts import Contacts, write_contacts

    d = np.random.default_rng(0).normal(size=(20, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    write_contacts(tmp_path / "c.ply", Contacts(0.05 * d, d))
    out, modules = _run(tmp_path, ["reconstruct", str(tmp_path / "c.ply"), "-o", str(tmp_path / "m.stl")])
    assert "watertight=True" in out
    assert not modules & {"rosbags", "mcap", "mcap_ros2"}, sorted(modules & {"rosbags", "mcap", "mcap_ros2"})
    assert "numpy" in modules and "trimesh" in modules  # the probe sees what the command did load


def test_the_tool_runs_blas_on_one_thread_unless_the_user_sets_it():
    """The commands parallelise on their own (threads, forked processes); OpenBLAS's pool only competes with
    them (cli/main.py)."""
    probe = (
        "import hapticli.cli.main, numpy; from threadpoolctl import threadpool_info; "
        "print(max(i['num_threads'] for i in threadpool_info() if i['internal_api'] == 'openblas'))"
    )
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    run = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "1"
    env["OPENBLAS_NUM_THREADS"] = "2"
    run = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert run.stdout.strip() == str(min(2, os.cpu_count() or 1))  # OpenBLAS takes no more threads than cores
