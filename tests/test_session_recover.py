"""A recorder killed with SIGKILL loses at most the last second; `recover` saves the rest."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

import hapticli
from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.session import schema
from hapticli.session.reader import load_session
from hapticli.session.recover import recover
from hapticli.session.writer import SessionWriter

# A recorder at 200 Hz (IMU frame + joint state per step) that prints "index wall-time" after each step.
WRITER = """
import sys, time
from types import SimpleNamespace
import numpy as np
from hapticli.session.writer import SessionWriter

w = SessionWriter(sys.argv[1], {"arm": {"name": "planar4"}})
w.attach_reference(b"solid x\\nendsolid x\\n")
start = time.time()
i = 0
while True:
    t = time.time()
    w.write_imu(SimpleNamespace(t=t, seq=i % 65536, device_time_us=0, orientation=np.array([0, 0, 0, 1.0]),
                linear_acceleration=np.zeros(3), gravity=np.array([0, 0, 9.81]), angular_velocity=np.zeros(3),
                calibration=np.array([3, 3, 3, 3])))
    w.write_joint_state(t, ["a", "b"], [0.1 * i, 0.2], [0.0, 0.0])
    print(i, repr(t), flush=True)
    i += 1
    time.sleep(max(0.0, start + 0.005 * i - time.time()))
"""


def _imu_frame(i: int) -> SimpleNamespace:
    return SimpleNamespace(
        t=10.0 + 0.01 * i,
        seq=i,
        device_time_us=0,
        orientation=np.array([0, 0, 0, 1.0]),
        linear_acceleration=np.full(3, 0.1 * i),
        gravity=np.array([0, 0, 9.81]),
        angular_velocity=np.zeros(3),
        calibration=np.array([3, 3, 3, 3]),
    )


def test_sigkill_mid_write_loses_at_most_the_last_second(tmp_path: Path) -> None:
    broken, fixed = tmp_path / "killed.mcap", tmp_path / "fixed.mcap"
    env = {**os.environ, "PYTHONPATH": str(Path(hapticli.__file__).parents[1])}
    child = subprocess.Popen([sys.executable, "-c", WRITER, str(broken)], stdout=subprocess.PIPE, text=True, env=env)
    assert child.stdout is not None
    lines = []
    for line in child.stdout:  # let it record ~1.5 s, then kill it mid-write
        lines.append(line)
        if len(lines) >= 300:
            break
    child.send_signal(signal.SIGKILL)
    lines += child.stdout.readlines()
    assert child.wait() == -signal.SIGKILL
    written_t = np.array([float(line.split()[1]) for line in lines])
    assert [int(line.split()[0]) for line in lines] == list(range(len(lines)))

    with pytest.raises(InputError, match="hapticli recover"):
        load_session(broken)
    result = CliRunner().invoke(cli, ["recover", str(broken), "-o", str(fixed), "-v"])
    assert result.exit_code == 0, result.output
    s = load_session(fixed)
    saved = len(s.imu.t)
    # Everything written up to a second before the kill is there, as a gap-free prefix; one step may
    # have been written but not yet printed when the signal came.
    assert saved >= np.count_nonzero(written_t <= written_t[-1] - 1.0)
    assert saved <= len(lines) + 1
    np.testing.assert_array_equal(s.imu.seq, np.arange(saved))
    assert len(s.joints.t) in (saved - 1, saved, saved + 1)
    assert s.lost_frames == 0
    assert s.reference_mesh == b"solid x\nendsolid x\n" and s.metadata["arm"] == {"name": "planar4"}
    total = sum(s.topics.values())
    assert result.stdout.startswith(f"saved {total} messages, 2 metadata records, 1 attachments")
    assert f"  {schema.IMU.name:<30}  {saved:>8}" in result.stdout.splitlines()
    with AnyReader([fixed], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        assert sum(1 for _ in reader.messages()) == total


def _chunked_session(path: Path, chunks: int, per_chunk: int) -> list[tuple[int, int]]:
    """A complete session whose chunks hold `per_chunk` IMU frames each; (offset, length) of each chunk (the
    writer's own flushes, every FLUSH_PERIOD of session time, are put off beyond the session's end)."""
    with SessionWriter(path, {"arm": {"name": "planar4"}}, flush_period=3600.0) as w:
        for i in range(chunks * per_chunk):
            w.write_imu(_imu_frame(i))
            if (i + 1) % per_chunk == 0:
                w.flush()
    with open(path, "rb") as f:
        index = make_reader(f).get_summary().chunk_indexes
    assert len(index) == chunks
    return [(c.chunk_start_offset, c.chunk_length) for c in index]


def test_a_torn_last_chunk_is_dropped_and_the_rest_saved(tmp_path: Path) -> None:
    full, cut, fixed = tmp_path / "full.mcap", tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    chunks = _chunked_session(full, chunks=4, per_chunk=50)
    start, length = chunks[2]
    cut.write_bytes(full.read_bytes()[: start + length // 2])
    r = recover(cut, fixed)
    assert not r.complete and r.bytes_kept == start and r.bytes_total == start + length // 2
    assert r.messages[schema.IMU.name] == 100 and r.torn_chunks == 0
    s = load_session(fixed, require=("imu",))
    np.testing.assert_array_equal(s.imu.seq, np.arange(100))
    np.testing.assert_array_equal(s.imu.linear_acceleration[:, 0], 0.1 * np.arange(100))


def test_a_corrupt_chunk_is_skipped_and_later_chunks_saved(tmp_path: Path) -> None:
    full, fixed = tmp_path / "full.mcap", tmp_path / "fixed.mcap"
    chunks = _chunked_session(full, chunks=4, per_chunk=50)
    data = bytearray(full.read_bytes())
    start, length = chunks[1]
    data[start + length // 2] ^= 0xFF
    full.write_bytes(bytes(data))
    with pytest.raises(InputError, match="hapticli recover"):
        load_session(full, require=("imu",))
    r = recover(full, fixed)
    assert r.complete and r.torn_chunks == 1 and r.messages[schema.IMU.name] == 150
    s = load_session(fixed, require=("imu",))
    np.testing.assert_array_equal(s.imu.seq, np.r_[0:50, 100:200])
    assert s.lost_frames == 50
