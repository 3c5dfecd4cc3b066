"""The output-file policy (hapticli.io.outputs), command by command: issue 18's cases 3, 5 and 12.

An output never replaces an input of the same command (case 3); an output that cannot be written is one
line with exit 2 and leaves nothing behind (case 5); an output's suffix names what is written there, a
SIGTERM leaves no hidden temporary file, and a garbage STL's error names the file, not a library's
internals (case 12).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from as_user import SAMPLE, cli, command, finished, hidden_files, no_space, one_error


def _inputs(tmp_path: Path) -> dict[str, Path]:
    paths = {
        "session": tmp_path / "stairs.mcap",
        "contacts": tmp_path / "contacts.ply",
        "mesh": tmp_path / "mesh.ply",
        "reference": tmp_path / "reference.stl",
    }
    shutil.copyfile(SAMPLE / "stairs.mcap", paths["session"])
    shutil.copyfile(SAMPLE / "stairs_contacts.ply", paths["contacts"])
    shutil.copyfile(SAMPLE / "stairs.stl", paths["reference"])
    import trimesh

    trimesh.load(SAMPLE / "stairs.stl").export(paths["mesh"])
    return paths


# (command line with {input} placeholders, the input it must not destroy)
SAME_AS_INPUT = [
    (["detect", "{session}", "-o", "{session}"], "session"),
    (["detect", "{session}", "-o", "{hard_link}"], "session"),  # another name of the same inode
    (["reconstruct", "{contacts}", "-o", "{contacts}", "--resolution", "16"], "contacts"),
    (["recover", "{session}", "-o", "{session}"], "session"),
    (["evaluate", "{mesh}", "{reference}", "--error-mesh", "{mesh}", "--samples", "1000"], "mesh"),
]


@pytest.mark.parametrize(("args", "victim"), SAME_AS_INPUT)
def test_an_output_never_replaces_an_input(tmp_path: Path, args: list[str], victim: str) -> None:
    paths = _inputs(tmp_path)
    hard_link = tmp_path / "same_inode.ply"
    os.link(paths["session"], hard_link)
    before = paths[victim].read_bytes()
    outcome = cli(*(a.format(**paths, hard_link=hard_link) for a in args))
    one_error(outcome, "is the input", "never replaces an input")
    assert paths[victim].read_bytes() == before


def test_info_does_not_write_the_reference_over_its_session(tmp_path: Path) -> None:
    session = tmp_path / "s.stl"  # a session under a mesh's name: the suffix check alone would let it through
    shutil.copyfile(SAMPLE / "stairs.mcap", session)
    before = session.read_bytes()
    one_error(cli("info", session, "--reference", session), "is the input")
    assert session.read_bytes() == before


def test_two_outputs_that_are_one_file_are_refused(tmp_path: Path) -> None:
    paths = _inputs(tmp_path)
    (tmp_path / "fig.png").symlink_to(tmp_path / "c.ply")
    one_error(
        cli("detect", paths["session"], "-o", tmp_path / "c.ply", "--plot", tmp_path / "fig.png"), "the same file"
    )
    assert not (tmp_path / "c.ply").exists()


# (command line, the file it writes), with {out} for a path that cannot be written
UNWRITABLE = [
    (["detect", "{session}", "-o", "{out}.ply"], "{out}.ply"),
    (["detect", "{session}", "--plot", "{out}.png", "-o", "-"], "{out}.png"),
    (["reconstruct", "{contacts}", "-o", "{out}.stl", "--resolution", "16"], "{out}.stl"),
    (["evaluate", "{mesh}", "{reference}", "--samples", "1000", "--plot", "{out}.png"], "{out}.png"),
    (["info", "{session}", "--reference", "{out}.stl"], "{out}.stl"),
    (["recover", "{session}", "-o", "{out}.mcap"], "{out}.mcap"),
    (["record", "--sim", "stairs", "-o", "{out}.mcap"], "{out}.mcap"),
    (["firmware", "{out}"], "{out}/hapticli_bno055/hapticli_bno055.ino"),
]


@pytest.mark.parametrize("where", ["is_a_directory", "read_only_directory", "under_a_plain_file"])
@pytest.mark.parametrize(("args", "written"), UNWRITABLE, ids=lambda v: v[0] if isinstance(v, list) else None)
def test_an_output_that_cannot_be_written_is_one_line(
    tmp_path: Path, read_only_dir: Path, args: list[str], written: str, where: str
) -> None:
    paths = _inputs(tmp_path)
    out = {
        "is_a_directory": tmp_path / "taken",
        "read_only_directory": read_only_dir / "out",
        "under_a_plain_file": tmp_path / "plain_file" / "out",
    }[where]
    (tmp_path / "plain_file").write_text("not a directory")
    if where == "is_a_directory":
        Path(written.format(out=out)).mkdir(parents=True)
    before = sorted(tmp_path.rglob("*"))
    one_error(cli(*(a.format(**paths, out=out) for a in args)))
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, no temporary file left


def test_a_full_disk_while_writing_an_output_is_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    paths = _inputs(tmp_path)
    out = tmp_path / "out" / "c.csv"
    outcome = finished(command("detect", paths["session"], "-o", out, preexec_fn=no_space(100)))
    one_error(outcome, str(out), "File too large")
    assert not out.exists() and hidden_files(out.parent) == []


def test_an_output_suffix_must_name_the_format_written(tmp_path: Path) -> None:
    paths = _inputs(tmp_path)
    one_error(cli("detect", paths["session"], "-o", tmp_path / "c.xyz"), "'.xyz'", ".ply, .csv")
    one_error(cli("recover", paths["session"], "-o", tmp_path / "fixed.bag"), "'.bag'", ".mcap")
    one_error(cli("info", paths["session"], "--reference", tmp_path / "r.obj"), "'.obj'", ".stl")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths.values())


def test_sigterm_during_recover_leaves_no_hidden_part_file(tmp_path: Path) -> None:
    broken = tmp_path / "killed.mcap"
    data = (SAMPLE / "stairs.mcap").read_bytes()
    broken.write_bytes(data[: len(data) // 2] * 4)  # no footer: a killed recording's, big enough to take a while
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    process = command("recover", broken, "-o", out_dir / "fixed.mcap")
    deadline = time.monotonic() + 60
    while not hidden_files(out_dir) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    assert hidden_files(out_dir), "recover finished before its temporary file could be seen"
    process.send_signal(signal.SIGTERM)
    outcome = finished(process)
    assert hidden_files(out_dir) == [] and not (out_dir / "fixed.mcap").exists()
    one_error(outcome, "terminated", code=143)


# SIGTERM from inside mkstemp, right after the file exists; a fresh interpreter, since a process with other
# threads (pytest's may have some) can take the signal on one of them, where the main thread's mask does not
# hold it back (the commands that write outputs run it on their one thread)
SIGTERM_IN_MKSTEMP = """
import os, signal, sys, tempfile
from pathlib import Path
from hapticli.errors import Terminated
from hapticli.io.atomic import atomic_output
made = tempfile.mkstemp
def mkstemp_then_sigterm(*args, **kwargs):
    out = made(*args, **kwargs)
    os.kill(os.getpid(), signal.SIGTERM)
    return out
tempfile.mkstemp = mkstemp_then_sigterm
try:
    with atomic_output(Path(sys.argv[1]) / "fixed.mcap") as tmp:
        tmp.write_bytes(b"never")
except Terminated:
    print("terminated")
"""


def test_sigterm_just_after_the_temporary_file_is_made_still_removes_it(tmp_path: Path) -> None:
    """The race that the test above can only hit by chance: SIGTERM arriving once the hidden file exists but
    before the block that removes it has begun."""
    run = subprocess.run([sys.executable, "-c", SIGTERM_IN_MKSTEMP, str(tmp_path)], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "terminated", run.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_garbage_stl_is_named_without_library_internals(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(bytes(range(256)) * 3)
    message = one_error(cli("evaluate", garbage, SAMPLE / "stairs.stl"), str(garbage), "not an STL file")
    assert "charset_normalizer" not in message and "ModuleNotFoundError" not in message
