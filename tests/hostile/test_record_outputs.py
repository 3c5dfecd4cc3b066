"""`record`'s output: one recorder per file, no clobbering, no symlinks, a full disk and SIGKILL survived.

Issue 18's cases 2 (two recorders on one output, a record that fails at start, a symlink at -o), 4 (a full
disk while recording) and 11 (a SIGKILLed recorder loses at most 0.5 s of session time on either bench).
"""

from __future__ import annotations

import importlib.util
import shutil
import signal
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from as_user import REPO, SAMPLE, cli, command, finished, hidden_files, no_space, one_error

from hapticli.session.reader import load_session
from hapticli.session.recover import recover
from hapticli.session.writer import SessionWriter


def _wait_for_start(directory: Path, process, timeout: float = 60.0) -> None:
    """Until the recorder has its output open (a lock, a part file or the output itself exists)."""
    deadline = time.monotonic() + timeout
    while not any(directory.iterdir()):
        assert process.poll() is None and time.monotonic() < deadline, "the first recorder did not start"
        time.sleep(0.05)


def test_a_second_recorder_on_the_same_output_is_refused(tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "s.mcap"
    first = command("record", "--sim", "stairs", "-o", out)
    _wait_for_start(out_dir, first)
    second = finished(command("record", "--sim", "stairs", "-o", out))
    first.send_signal(signal.SIGINT)  # enough: the first one stops, retracts and finishes its file
    first_outcome = finished(first)
    one_error(second, str(out), "another recorder")
    assert first_outcome.code == 130, first_outcome.stderr
    assert len(load_session(out).imu.t) > 0
    assert hidden_files(out_dir) == []


def test_an_existing_session_is_replaced_only_with_force(session: Path) -> None:
    before = session.read_bytes()
    one_error(cli("record", "--sim", "stairs", "-o", session), str(session), "--force")
    assert session.read_bytes() == before


@pytest.mark.parametrize("existing", [False, True], ids=["no file before", "a session before, --force"])
def test_a_record_that_fails_at_start_leaves_the_output_as_it_was(session: Path, existing: bool) -> None:
    """A real arm whose drives do not answer (no CAN node on the bus): the fault comes before any sample,
    and the output is left as it was: absent, or the session that was there."""
    out = session if existing else session.with_name("new.mcap")
    before = session.read_bytes()
    outcome = cli(
        "record",
        "--arm",
        "planar4",
        "--contacts",
        "3",
        "--object",
        SAMPLE / "stairs.stl",
        "--port",
        "loop://",
        "--can-interface",
        "virtual",
        "--can-channel",
        f"hostile-{time.monotonic_ns()}",
        *(["--force"] if existing else []),
        "-o",
        out,
    )
    assert session.read_bytes() == before and out.exists() == existing
    assert hidden_files(session.parent) == []
    one_error(outcome, "no answer", code=4)
    assert "nothing was recorded" in outcome.stdout


@pytest.mark.parametrize("force", [False, True])
def test_record_does_not_write_through_a_symlink(tmp_path: Path, force: bool) -> None:
    target = tmp_path / "elsewhere.mcap"
    shutil.copyfile(SAMPLE / "stairs.mcap", target)
    before = target.read_bytes()
    link = tmp_path / "link.mcap"
    link.symlink_to(target)
    one_error(cli("record", "--sim", "stairs", *(["--force"] if force else []), "-o", link), "symbolic link")
    assert target.read_bytes() == before and link.is_symlink()


def test_a_full_disk_while_recording_is_one_line_and_the_part_written_is_recoverable(tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    outcome = finished(command("record", "--sim", "stairs", "-o", out, preexec_fn=no_space(400_000)))
    one_error(outcome, str(out), "File too large", "hapticli recover")
    fixed = tmp_path / "fixed.mcap"
    saved = recover(out, fixed)
    assert not saved.complete and saved.total > 1000
    s = load_session(fixed)
    assert s.imu.t[-1] - s.imu.t[0] > 5.0  # seconds of the session, not just its start
    assert hidden_files(tmp_path) == []


def _frame(i: int) -> SimpleNamespace:
    return SimpleNamespace(
        t=0.01 * i,
        seq=i % 65536,
        device_time_us=10_000 * i,
        orientation=np.array([0.0, 0.0, 0.0, 1.0]),
        linear_acceleration=np.full(3, 0.001 * i),
        gravity=np.array([0.0, 0.0, 9.81]),
        angular_velocity=np.zeros(3),
        calibration=np.array([3, 3, 3, 3]),
    )


def _newest_saved(data: bytes, tmp_path: Path) -> float:
    """The newest IMU stamp `recover` saves from `data`, the bytes a killed writer left on disk."""
    snapshot, fixed = tmp_path / "snapshot.mcap", tmp_path / "snapshot_fixed.mcap"
    snapshot.write_bytes(data)
    fixed.unlink(missing_ok=True)
    recover(snapshot, fixed)
    return float(load_session(fixed, require=("imu",)).imu.t[-1])


def test_what_a_killed_writer_leaves_lags_at_most_half_a_second_of_session_time(tmp_path: Path) -> None:
    """20 s of session time written in a fraction of a second, as the lock-step bench does: at each moment
    the bytes the OS has (what survives a SIGKILL: Python's own buffer does not) hold all but the last 0.5 s."""
    path = tmp_path / "s.mcap"
    lags = []
    with SessionWriter(path, {}, fsync=False) as w:
        for i in range(2000):
            f = _frame(i)
            w.write_imu(f)
            w.write_joint_state(f.t, ["a"], [0.001 * i], [0.0])
            if i % 97 == 50:
                lags.append(f.t - _newest_saved(path.read_bytes(), tmp_path))
    assert max(lags) <= 0.5, lags


def _kill_loss():
    spec = importlib.util.spec_from_file_location("kill_loss", REPO / "benchmarks" / "kill_loss.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_sigkilled_recorder_loses_at_most_half_a_second_of_session_time(tmp_path: Path) -> None:
    """The whole recorder on the lock-step bench (the fast one: six session seconds per wall second),
    killed mid-session. benchmarks/kill_loss.py measures both benches over many kills; the real-time one
    is left to it, as a loaded machine can make that bench's drives time out before the kill."""
    killed, saved = _kill_loss().kill_once("lockstep", 20.0, tmp_path)
    assert killed >= 20.0 and -0.05 <= killed - saved <= 0.5, (killed, saved)  # the clock lines: 2 ms of wall time
