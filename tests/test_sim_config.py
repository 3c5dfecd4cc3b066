"""The sim file: documented defaults, partial overrides, and errors that name the key."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from hapticli.errors import ConfigError
from hapticli.sim.config import load_sim_config


def test_defaults_are_the_documented_ones():
    c = load_sim_config(None, 0)
    assert c.object.name == "stairs" and c.object.position.tolist() == [0.25, 0.0]
    assert c.sensor.yaw_offset == pytest.approx(np.radians(37.0))
    assert c.sensor.orientation_noise == pytest.approx(np.radians(1.0))
    assert c.sensor.rate_hz == 100.0 and c.link_length_error_std == 0.001
    assert c.lockstep and c.time_scale == 2.5 and c.approach_speed == 0.02
    assert "yaw_offset_deg = 37.0" in c.source


def test_a_user_file_overrides_only_its_keys(tmp_path):
    p = tmp_path / "sim.toml"
    p.write_text('time_scale = 8\n[object]\nname = "halfpipe"\n[sensor]\nyaw_offset_deg = -10\n')
    c = load_sim_config(p, 3)
    assert c.seed == 3 and c.time_scale == 8.0 and c.object.name == "halfpipe"
    assert c.sensor.yaw_offset == pytest.approx(np.radians(-10.0))
    assert c.sensor.accel_noise == 0.05  # untouched default
    # the merged text is a complete sim file that loads to the same values
    again = tomllib.loads(c.source)
    assert again["object"]["name"] == "halfpipe" and again["spring"]["impact_gain"] == 600.0
    reloaded = tmp_path / "merged.toml"
    reloaded.write_text(c.source)
    assert load_sim_config(reloaded, 3).sensor == c.sensor


def test_overrides_apply_after_the_file():
    c = load_sim_config(None, 0, {"object": {"name": "/work/shared/meshes/torus.stl"}})
    assert c.object.name.endswith("torus.stl")
    assert tomllib.loads(c.source)["object"]["name"].endswith("torus.stl")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[sensor]\naccel_noise = -1\n", "sensor.accel_noise: must be non-negative"),
        ("[sensor]\nacel_noise = 1\n", "unknown key 'acel_noise'"),
        ("[spring]\nimpact_gain = 'big'\n", "spring.impact_gain: expected float"),
        ("[object]\nposition = [0.2]\n", "object.position: expected 2 numbers"),
        ("time_scale = 0\n", "time_scale: must be positive"),
        ("[sensor]\nrate_hz = 5000\n", "sensor.rate_hz: must be 1..1000"),
        ("object = 3\n", "'object' must be a table"),
        ("[sensor\n", "TOML error"),
    ],
)
def test_bad_values_name_the_key(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace(".", r"\.")):
        load_sim_config(p, 0)


def test_bad_seed_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="seed"):
        load_sim_config(None, -1)
    with pytest.raises(ConfigError, match="no such file"):
        load_sim_config(tmp_path / "none.toml", 0)


def test_the_same_seed_gives_the_same_noise_streams():
    a, b = load_sim_config(None, 9).rng(), load_sim_config(None, 9).rng()
    assert a.normal(size=5).tolist() == b.normal(size=5).tolist()
    assert load_sim_config(None, 10).rng().normal() != load_sim_config(None, 9).rng().normal()


def test_an_arm_files_sim_table_sits_between_the_defaults_and_the_sim_file(tmp_path):
    arm_defaults = {"object": {"position": [0.32, 0.0]}}
    assert load_sim_config(None, arm_defaults=arm_defaults).object.position[0] == 0.32
    p = tmp_path / "s.toml"
    p.write_text("[object]\nposition = [0.28, 0.01]\n")
    assert load_sim_config(p, arm_defaults=arm_defaults).object.position.tolist() == [0.28, 0.01]
    with pytest.raises(ConfigError, match=r"arm file's \[sim\] table: unknown key 'colour'"):
        load_sim_config(None, arm_defaults={"colour": "red"})


def test_the_pad_radius_is_the_arm_files_and_a_sim_file_naming_it_is_refused(tmp_path):
    # one source of truth for the simulator and the detector: the sensor's radius lives in the arm file
    p = tmp_path / "s.toml"
    p.write_text("[spring]\npad_radius = 0.01\n")
    with pytest.raises(
        ConfigError, match=r"s\.toml\.spring\.pad_radius: no longer a sim setting: .*sensor\.pad_radius"
    ):
        load_sim_config(p, 0)
    with pytest.raises(ConfigError, match=r"\[sim\] table\.spring\.pad_radius: no longer a sim setting"):
        load_sim_config(None, arm_defaults={"spring": {"pad_radius": 0.01}})
    assert "pad_radius" not in tomllib.loads(load_sim_config(None, 0).source)["spring"]
