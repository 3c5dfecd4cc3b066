"""Issue 18: the session reader under random damage. Truncations and byte flips anywhere in a recorded
session: loading either fails with one `error:` line (exit 2 from the CLI), or gives data identical to
the intact file's; never a traceback, never different numbers read as good."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.errors import InputError
from hapticli.session.reader import Session, load_session

TRIALS = 300  # byte-flip trials (plus truncations); each loads a 2-contact session once
PARTS = ("imu", "joints", "ground_truth", "events")


def _same(a: Session, b: Session) -> bool:
    """Every array and value of the two sessions equal (NaN-free data: a plain comparison)."""
    for part in ("imu", "joints", "ground_truth"):
        x, y = getattr(a, part), getattr(b, part)
        for name, value in vars(x).items():
            other = getattr(y, name)
            if isinstance(value, np.ndarray):
                if value.shape != other.shape or not np.array_equal(value, other):
                    return False
            elif value != other:
                return False
    return (a.events, a.metadata, a.reference_mesh, a.topics) == (b.events, b.metadata, b.reference_mesh, b.topics)


def _load_or_refuse(path: Path, intact: Session) -> str:
    """'refused' or 'identical'; anything else fails the test."""
    try:
        s = load_session(path, require=PARTS)
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)
        return "refused"
    assert _same(s, intact), f"{path}: damaged data read as good"
    return "identical"


def test_random_byte_flips_are_refused_or_harmless(recorded: Path, tmp_path: Path) -> None:
    intact = load_session(recorded, require=PARTS)
    data = recorded.read_bytes()
    rng = np.random.default_rng(18)
    outcomes = []
    damaged = tmp_path / "damaged.mcap"
    for trial in range(TRIALS):
        mutated = bytearray(data)
        # one to 16 bytes, at one spot or scattered
        n = int(rng.integers(1, 17))
        if trial % 2:
            at = int(rng.integers(0, len(data) - n))
            spots = range(at, at + n)
        else:
            spots = rng.integers(0, len(data), n)
        for k in spots:
            mutated[k] ^= int(rng.integers(1, 256))
        damaged.write_bytes(bytes(mutated))
        outcomes.append(_load_or_refuse(damaged, intact))
    assert outcomes.count("refused") >= 0.95 * TRIALS  # every CRC is stored: next to nothing gets through


def test_random_truncations_are_refused(recorded: Path, tmp_path: Path) -> None:
    intact = load_session(recorded, require=PARTS)
    data = recorded.read_bytes()
    rng = np.random.default_rng(1)
    cut = tmp_path / "cut.mcap"
    for size in [0, 1, 8, 9, len(data) - 1, len(data) - 8, *rng.integers(0, len(data), 30)]:
        cut.write_bytes(data[: int(size)])
        assert _load_or_refuse(cut, intact) == "refused"


def test_the_cli_exits_2_with_one_line_on_damage(recorded: Path, tmp_path: Path) -> None:
    """The same through the commands: `info --require`, `detect` (exit 2, one line, no traceback)."""
    data = recorded.read_bytes()
    rng = np.random.default_rng(3)
    damaged = tmp_path / "damaged.mcap"
    for trial in range(12):
        mutated = bytearray(data[: len(data) - int(rng.integers(0, 2)) * int(rng.integers(1, len(data)))])
        for k in rng.integers(0, len(mutated), 4):
            mutated[k] ^= 0x5A
        damaged.write_bytes(bytes(mutated))
        for args in (["info", "--require", "imu,joints"], ["detect", "-o", str(tmp_path / "c.ply")]):
            result = CliRunner().invoke(cli, [args[0], str(damaged), *args[1:]])
            assert result.exception is None or isinstance(result.exception, SystemExit), (trial, result.exception)
            assert result.exit_code == 2, (trial, args, result.output)
            assert len(result.stderr.strip().splitlines()) == 1 and result.stderr.startswith("error: ")
    assert not (tmp_path / "c.ply").exists()
