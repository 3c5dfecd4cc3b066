"""One rule for every command (issue 16): '-' is a stream where one makes sense and refused where it does
not, options are checked before any output is written, signals exit 128 + the signal's number, -v/-q work
after the subcommand, every length option takes units, metavars name what they take, misspelt keys in arm
and plan files get the closest known key through the CLI."""

from __future__ import annotations

import logging
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import hapticli
import hapticli.arms
from hapticli.cli.main import COMMANDS, cli
from hapticli.cli.options import InputFile, Length, Plane, Point
from hapticli.session.reader import load_session

REPO = Path(hapticli.__file__).resolve().parents[1]
SAMPLE = REPO / "sample_data"


def run(*args: object) -> click.testing.Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def error_line(result: click.testing.Result) -> str:
    assert "Traceback" not in result.output, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, result.stderr
    return lines[0]


def commands() -> dict[str, click.Command]:
    ctx = click.Context(cli, info_name="hapticli")
    return {name: cli.get_command(ctx, name) for name in COMMANDS}


def test_record_refuses_stdout_and_writes_no_file_named_dash(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = run("record", "--sim", "stairs", "-o", "-")
    assert result.exit_code == 2
    assert "cannot go to stdout" in error_line(result)
    assert not (tmp_path / "-").exists()


@pytest.mark.parametrize("option", [("--explore", "0"), ("--until", "-2mm")])
def test_a_refused_exploration_value_is_the_only_line_on_stderr(tmp_path: Path, option: tuple[str, str]) -> None:
    result = run("record", "--sim", "halfpipe", "--explore", "3", *option, "-o", tmp_path / "s.mcap")
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [error_line(result)], result.stderr
    assert not list(tmp_path.iterdir())


def test_detect_with_a_bad_plot_name_writes_no_contacts(tmp_path: Path) -> None:
    contacts = tmp_path / "c.ply"
    result = run("detect", SAMPLE / "stairs.mcap", "-o", contacts, "--plot", tmp_path / "bad.jpg")
    assert result.exit_code == 2
    assert "--plot" in error_line(result)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_detect_writes_csv_to_stdout_for_dash() -> None:
    result = run("-q", "detect", SAMPLE / "stairs.mcap", "-o", "-")
    assert result.exit_code == 0, result.stderr
    assert "x,y,z,nx,ny,nz" in result.stdout


@pytest.mark.parametrize("where", ["before", "after"])
def test_verbose_and_quiet_before_or_after_the_subcommand(tmp_path: Path, where: str) -> None:
    def detect(flag: str) -> click.testing.Result:
        args = ["detect", SAMPLE / "stairs.mcap", "-o", tmp_path / "c.ply"]
        return run(flag, *args) if where == "before" else run(*args, flag)

    verbose, quiet = detect("-v"), detect("-q")
    assert verbose.exit_code == quiet.exit_code == 0, verbose.stderr + quiet.stderr
    assert "INFO: thresholds:" in verbose.stderr
    assert quiet.stderr == ""


@pytest.mark.parametrize(("flags", "level"), [(("-v", "-v"), logging.DEBUG), (("-v", "-q"), logging.ERROR)])
def test_verbosity_adds_up_across_the_subcommand(tmp_path: Path, flags: tuple[str, str], level: int) -> None:
    result = run(flags[0], "info", SAMPLE / "stairs.mcap", flags[1])
    assert result.exit_code == 0, result.stderr
    assert logging.getLogger("hapticli").level == level


def length_options() -> list[tuple[str, str]]:
    """(command, flag) of every option whose type is a length, a point or a plane; and no plain number
    option may speak of metres in its help (a new length option that takes only bare metres cannot escape)."""
    found = []
    for name, command in commands().items():
        for param in command.params:
            if not isinstance(param, click.Option):
                continue
            if isinstance(param.type, Length | Point | Plane):
                found.append((name, max(param.opts, key=len)))
            elif isinstance(param.type, click.types.FloatParamType):
                assert not re.search(r"\[m\]|metre|\bm\b", param.help or ""), (name, param.opts, param.help)
    return found


LENGTH_VALUES = {Length: ("80mm", 0.08), Point: ("80mm,8cm,0.08", (0.08, 0.08, 0.08)), Plane: ("z=80mm", 0.08)}


@pytest.mark.parametrize(("name", "flag"), length_options(), ids=lambda v: v)
def test_every_length_option_takes_units(name: str, flag: str) -> None:
    command = commands()[name]
    param = next(p for p in command.params if flag in getattr(p, "opts", ()))
    kind = next(k for k in LENGTH_VALUES if isinstance(param.type, k))
    text, metres = LENGTH_VALUES[kind]
    required = [f"{p.human_readable_name.lower()}.ply" for p in command.params if isinstance(p, click.Argument)]
    options = [
        a
        for p in command.params
        if isinstance(p, click.Option) and p.required and p is not param
        for a in (p.opts[0], "o.stl")
    ]
    ctx = command.make_context(name, [*required, *options, flag, text], parent=click.Context(cli))
    value = ctx.params[param.name]
    value = value[0] if param.multiple else value
    if kind is Plane:
        assert tuple(value.normal) == (0.0, 0.0, 1.0) and value.offset == pytest.approx(metres)
    else:
        assert value == pytest.approx(metres)


def test_lengths_are_found_in_every_command_that_has_them() -> None:
    flags = set(length_options())
    assert {("reconstruct", "--depth"), ("reconstruct", "--value-noise"), ("evaluate", "--tau")} <= flags
    assert ("evaluate", "--support-band") in flags and ("reconstruct", "--interior") in flags


GENERIC = {"TEXT", "PATH", "FILE", "DIRECTORY", "INTEGER", "FLOAT", "INTEGER RANGE", "FLOAT RANGE", "BOOLEAN"}


def test_every_value_has_a_metavar_that_names_it() -> None:
    generic = []
    for name, command in commands().items():
        ctx = click.Context(command, info_name=name)
        for param in command.params:
            if isinstance(param, click.Option) and (param.is_flag or param.count):
                continue
            if param.make_metavar(ctx) in GENERIC:
                generic.append(f"{name} {param.opts[-1]}: {param.make_metavar(ctx)}")
    assert generic == []


PLANAR4 = (Path(hapticli.arms.__file__).parent / "planar4.toml").read_text()
PLAN = "[[rays]]\nstart = [0.25, 0.0, 0.15]\ndirection = [0.0, 0.0, -1.0]\nmax_travel = 0.05\n"


@pytest.mark.parametrize(
    ("old", "new", "hint"),
    [("bitrate = ", "bitrte = ", "bitrate"), ("tpdo_period_ms = ", "tpdo_period = ", "tpdo_period_ms")],
)
def test_a_misspelt_arm_key_is_one_error_line_with_the_closest_key(
    tmp_path: Path, old: str, new: str, hint: str
) -> None:
    arm = tmp_path / "my_arm.toml"
    arm.write_text(PLANAR4.replace(old, new, 1))
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    result = run("record", "--arm", arm, "--plan", plan, "-o", tmp_path / "s.mcap")
    assert result.exit_code == 2
    assert f"{arm}: bus: unknown key '{new.split()[0]}' (did you mean '{hint}'?)" in error_line(result)
    assert not (tmp_path / "s.mcap").exists()


def test_a_misspelt_plan_key_is_one_error_line_with_the_closest_key(tmp_path: Path) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN.replace("max_travel", "max_travle"))
    result = run("record", "--sim", "stairs", "--plan", plan, "-o", tmp_path / "s.mcap")
    assert result.exit_code == 2
    assert "rays[0]: unknown key 'max_travle' (did you mean 'max_travel'?)" in error_line(result)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_record_with_its_exit_code_and_a_complete_session(tmp_path: Path, sig, code: int) -> None:
    out = tmp_path / "s.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hapticli", "record", "--sim", "stairs", "--contacts", "4", "--lockstep", "-o", out],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # the first ray done: the arm is on its way to the second
            if "ray 1/4" in line:
                break
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert f"stopped by {sig.name}" in err
    kinds = [e.kind for e in load_session(out).events]  # readable: the footer and every CRC are there
    assert "stopped" in kinds and "end" in kinds and kinds.count("contact") >= 1


def test_every_progress_line_names_the_file_it_is_about(tmp_path: Path) -> None:
    """Several jobs on one terminal (`make -j`): each line starts with one of the command's files."""
    session, mesh = SAMPLE / "stairs.mcap", tmp_path / "m.stl"
    runs = [
        ("detect", session, "-o", tmp_path / "c.ply"),
        ("reconstruct", session, "-o", mesh, "--resolution", "32"),
        ("evaluate", mesh, session, "--samples", "2000", "--plot", tmp_path / "o.png"),
    ]
    for args in runs:
        result = run(*args)
        assert result.exit_code == 0, result.stderr
        files = [str(a) for a in args if isinstance(a, Path)]
        lines = result.stderr.splitlines()
        assert lines and all(line.startswith(tuple(f"{f}: " for f in files)) for line in lines), lines


# the file options that are written, not read (io.outputs.check_outputs decides whether '-' may be given)
OUTPUTS = {
    ("record", "--output"),
    ("detect", "--output"),
    ("detect", "--plot"),
    ("reconstruct", "--output"),
    ("reconstruct", "--contour"),
    ("evaluate", "--plot"),
    ("evaluate", "--error-mesh"),
    ("info", "--reference"),
    ("export", "--output"),
    ("export", "--layout"),
    ("recover", "--output"),
    ("study", "--output"),
    ("firmware", "directory"),
}


def test_every_file_read_refuses_stdin_where_it_cannot_be_a_stream() -> None:
    """Every path a command reads is an InputFile ('-' refused with the reason), unless it is an output;
    a new path option cannot escape. Contacts may come from stdin: reconstruct INPUT, export --contacts."""
    readers = []
    for name, command in commands().items():
        ctx = click.Context(command, info_name=name)
        for param in command.params:
            flag = max(param.opts, key=len) if isinstance(param, click.Option) else param.name
            if isinstance(param.type, InputFile):
                with pytest.raises(click.BadParameter, match=r"'-' \(stdin\): .* cannot be read from a stream"):
                    param.type.convert("-", param, ctx)
                readers.append((name, flag))
            elif isinstance(param.type, click.Path):
                assert (name, flag) in OUTPUTS | {("export", "--contacts")}, (name, flag)
    assert {("detect", "session"), ("evaluate", "mesh"), ("record", "--plan"), ("study", "study_file")} <= set(readers)


def test_file_options_complete_file_names(tmp_path: Path) -> None:
    """Shell completion offers files for every path option, the outputs too."""
    for name, command in commands().items():
        for param in command.params:
            if isinstance(param, click.Option) and param.name in ("output", "plot", "contour_path"):
                assert isinstance(param.type, click.Path), (name, param.opts)


def test_info_checks_require_before_writing_the_reference(tmp_path: Path) -> None:
    reference = tmp_path / "ref.stl"
    result = run("info", SAMPLE / "stairs.mcap", "--reference", reference, "--require", "imu,bogus")
    assert result.exit_code == 2
    assert "--require" in error_line(result)
    assert not reference.exists()
