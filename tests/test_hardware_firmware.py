"""`hapticli firmware DIR` and the sketch's agreement with the frame layout in bno055_frame.py."""

from __future__ import annotations

import re
from importlib import resources

from click.testing import CliRunner

from hapticli.cli.main import cli
from hapticli.hardware import bno055_frame

SKETCH = resources.files("hapticli.hardware").joinpath("firmware", "hapticli_bno055", "hapticli_bno055.ino")


def test_firmware_writes_sketch_and_refuses_to_overwrite(tmp_path):
    runner = CliRunner()
    result = runner.invoke(cli, ["firmware", str(tmp_path)])
    assert result.exit_code == 0, result.output
    written = tmp_path / "hapticli_bno055" / "hapticli_bno055.ino"
    assert written.read_bytes() == SKETCH.read_bytes()
    written.write_text("edited")
    again = runner.invoke(cli, ["firmware", str(tmp_path)])
    assert again.exit_code == 2 and "--force" in again.output
    assert written.read_text() == "edited"
    forced = runner.invoke(cli, ["firmware", str(tmp_path), "--force"])
    assert forced.exit_code == 0 and written.read_bytes() == SKETCH.read_bytes()


def test_sketch_matches_the_documented_frame():
    text = SKETCH.read_text()
    assert "hapticli/hardware/bno055_frame.py" in text  # it cites the one layout definition
    assert int(re.search(r"PAYLOAD_LEN = (\d+);", text).group(1)) == bno055_frame.PAYLOAD.size
    assert "0x1021" in text and "0xFFFF" in text  # CRC-16/CCITT-FALSE polynomial and init
    assert "OPERATION_MODE_NDOF" in text and "PERIOD_US = 10000" in text
    # the register bursts land at the payload offsets of the layout
    assert "read_registers(REG_QUATERNION, frame + 6, 20)" in text
    assert "read_registers(REG_GYRO, frame + 26, 6)" in text
    assert "read_registers(REG_CALIB_STAT, frame + 32, 1)" in text
