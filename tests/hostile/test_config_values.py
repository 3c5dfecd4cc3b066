"""Arm, plan and sim files: a misspelt key is refused with the closest known one, every value is finite and
in range (issue 18's case 8, issue 16's strict configuration).

Nothing in a configuration file is ignored or taken as it comes: a typo in an arm file would otherwise fall
back to a default on a real arm, an infinite velocity limit would reach the drives, a negative spring
length would move every contact, and a NaN counts-per-radian would surface as a hardware fault.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from as_user import cli, one_error

import hapticli.arms
from hapticli.config.arm import load_arm
from hapticli.errors import ConfigError
from hapticli.record.plan import load_plan
from hapticli.sim.config import load_sim_config

PLANAR4 = (Path(hapticli.arms.__file__).parent / "planar4.toml").read_text()


def _arm(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    assert old in PLANAR4
    path = tmp_path / "my_arm.toml"
    path.write_text(PLANAR4.replace(old, new, count))
    return path


BAD_VALUES = [
    ("max_velocity = 1.5", "max_velocity = inf", r"joints\[0\]\.max_velocity: must be a finite number, got inf"),
    ("max_acceleration = 6.0", "max_acceleration = -6.0", r"joints\[0\]\.max_acceleration: must be > 0"),
    ("counts_per_radian = 651.8986", "counts_per_radian = nan", r"joints\[0\]\.counts_per_radian: must be a finite"),
    ("lower = -0.5", "lower = -inf", r"joints\[0\]\.lower: must be a finite number"),
    (
        "zero_offset = 2048",
        "zero_offset = 4294967296",
        r"joints\[0\]\.zero_offset: must be >= -2147483648 and <= 2147483647",
    ),
    ("origin_xyz = [0.16, 0.0, 0.0]", "origin_xyz = [nan, 0.0, 0.0]", r"joints\[1\]\.origin_xyz: expected 3 finite"),
    ("spring_length = 0.015", "spring_length = nan", r"sensor\.spring_length: must be a finite number"),
    ("spring_length = 0.015", "spring_length = -0.015", r"sensor\.spring_length: must be > 0, got -0.015"),
    ("max_bend_deg = 40.0", "max_bend_deg = 400.0", r"sensor\.max_bend_deg: must be > 0 and <= 90"),
    ("pad_radius = 0.008", "pad_radius = 0.0", r"sensor\.pad_radius: must be > 0 and <= 0.05, got 0.0"),
    ("pad_radius = 0.008", "pad_radius = 0.08", r"sensor\.pad_radius: must be > 0 and <= 0.05, got 0.08"),
    ("pad_radius = 0.008", "pad_radius = nan", r"sensor\.pad_radius: must be a finite number"),
    ("pad_radius = 0.008", 'pad_radius = "8mm"', r"sensor\.pad_radius: expected float"),
    ("baudrate = 1000000", "baudrate = 0", r"sensor\.baudrate: must be > 0"),
    ("bitrate = 1000000", "bitrate = -1", r"bus\.bitrate: must be > 0"),
    ("origin_rpy = [0.0, 1.5707963267948966, 0.0]", "origin_rpy = [0.0, inf, 0.0]", r"tip\.origin_rpy: expected 3"),
]


@pytest.mark.parametrize(("old", "new", "message"), BAD_VALUES, ids=[b[1] for b in BAD_VALUES])
def test_an_arm_value_that_is_not_finite_or_out_of_range_is_refused(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = _arm(tmp_path, old, new)
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ": " + message):
        load_arm(path)


MISSPELT = [
    ("bitrate = 1000000", "bitrte = 1000000", "bus: unknown key 'bitrte' (did you mean 'bitrate'?)"),
    ("tpdo_period_ms = 10", "tpdo_period = 10", "bus: unknown key 'tpdo_period' (did you mean 'tpdo_period_ms'?)"),
    ("max_velocity = 1.5", "max_velocty = 1.5", "joints[0]: unknown key 'max_velocty' (did you mean 'max_velocity'?)"),
    ("spring_length = 0.015", "spring_lenght = 0.015", "unknown key 'spring_lenght' (did you mean 'spring_length'?)"),
    ('name = "planar4"', 'nmae = "planar4"', "unknown key 'nmae' (did you mean 'name'?)"),
    ("[tip]", "[tip]\nwobble = 3", "tip: unknown key 'wobble' (known: origin_rpy, origin_xyz)"),
]


@pytest.mark.parametrize(("old", "new", "message"), MISSPELT, ids=[m[1].split()[0] for m in MISSPELT])
def test_a_misspelt_arm_key_is_refused_with_the_closest_known_key(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = _arm(tmp_path, old, new)
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*" + re.escape(message)):
        load_arm(path)


def test_a_bad_arm_file_is_an_input_error_before_any_hardware(tmp_path: Path) -> None:
    """counts_per_radian = nan on a real arm: exit 2 naming the file and key, not a drive fault (exit 4)."""
    path = _arm(tmp_path, "counts_per_radian = 651.8986", "counts_per_radian = nan")
    plan = tmp_path / "plan.toml"
    plan.write_text("[[rays]]\nstart = [0.25, 0.0, 0.15]\ndirection = [0.0, 0.0, -1.0]\nmax_travel = 0.05\n")
    outcome = cli("record", "--arm", path, "--plan", plan, "-o", tmp_path / "s.mcap")
    one_error(outcome, str(path), "counts_per_radian")
    assert not (tmp_path / "s.mcap").exists()


PLAN = "approach_speed = 0.02\n[[rays]]\nstart = [0.25, 0.0, 0.15]\ndirection = [0.0, 0.0, -1.0]\nmax_travel = 0.05\n"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("approach_speed", "approach_sped", "unknown key 'approach_sped' (did you mean 'approach_speed'?)"),
        ("max_travel", "max_travle", "rays[0]: unknown key 'max_travle' (did you mean 'max_travel'?)"),
        ("[[rays]]", "safe_hieght = 0.2\n[[rays]]", "unknown key 'safe_hieght' (did you mean 'safe_height'?)"),
    ],
)
def test_a_misspelt_plan_key_is_refused_with_the_closest_known_key(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = tmp_path / "plan.toml"
    path.write_text(PLAN.replace(old, new))
    with pytest.raises(ConfigError, match=re.escape(str(path)) + ".*" + re.escape(message)):
        load_plan(path)


def test_a_misspelt_sim_key_gets_the_closest_known_key(tmp_path: Path) -> None:
    path = tmp_path / "sim.toml"
    path.write_text("[sensor]\nacel_noise = 0.1\n")
    with pytest.raises(ConfigError, match=re.escape("unknown key 'acel_noise' (did you mean 'accel_noise'?)")):
        load_sim_config(path)


def test_the_shipped_arms_pass_every_check() -> None:
    for name in ("planar4", "arm6"):
        assert load_arm(name).sensor.spring_length > 0
