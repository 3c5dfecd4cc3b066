"""The sim file: every parameter of the simulated bench, with documented defaults in default_sim.toml.

A user's sim file overrides only the keys it names; unknown keys are errors (a typo must not silently fall
back to a default). The merged text goes into the session metadata so that a session can be re-simulated.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.toml import check_keys, get, get_vector, read_toml
from hapticli.errors import ConfigError

DEFAULT_SIM = "default_sim.toml"
# Keys that left the sim file for the arm file: one source of truth, which the detector reads too
MOVED = {"pad_radius": "sensor.pad_radius of the arm file"}


@dataclass(frozen=True)
class ObjectConfig:
    name: str  # 'stairs', 'halfpipe' or an STL path
    longest_side: float  # m, STL scaling
    position: np.ndarray  # (2,) m, footprint centre on the table in the base frame
    yaw: float  # rad


@dataclass(frozen=True)
class SpringConfig:
    max_compression: float  # m
    impact_gain: float  # 1/s: peak acceleration per approach speed
    ringing_hz: float
    ringing_decay_s: float
    release_time_s: float


@dataclass(frozen=True)
class SensorNoiseConfig:
    rate_hz: float
    yaw_offset: float  # rad, earth frame about the base's z
    orientation_noise: float  # rad RMS angle
    orientation_noise_tau_s: float
    accel_noise: float  # m/s^2 per axis
    gyro_noise: float  # rad/s per axis
    warmup_s: float


@dataclass(frozen=True)
class SimConfig:
    seed: int
    time_scale: float
    lockstep: bool  # the lock-step bench (sim/lockstep.py) instead of the emulated one; time_scale unused
    object: ObjectConfig
    link_length_error_std: float  # m
    spring: SpringConfig
    sensor: SensorNoiseConfig
    approach_speed: float  # m/s
    retract_speed: float  # m/s
    source: str  # the merged TOML text (defaults + the user's file), for session metadata

    def rng(self) -> np.random.Generator:
        """The root generator; callers spawn one child per noise source in a fixed order."""
        return np.random.default_rng(self.seed)


def _default_text() -> str:
    return resources.files("hapticli.sim").joinpath(DEFAULT_SIM).read_text(encoding="utf-8")


def _merge(base: dict[str, Any], over: dict[str, Any], where: str) -> dict[str, Any]:
    if moved := sorted(over.keys() & MOVED.keys()):
        raise ConfigError(f"{where}.{moved[0]}: no longer a sim setting: it is the {MOVED[moved[0]]}")
    check_keys(over, base, where)
    out = dict(base)
    for key, value in over.items():
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: '{key}' must be a table")
            out[key] = _merge(base[key], value, f"{where}.{key}")
        else:
            out[key] = value
    return out


def _positive(value: float, where: str, allow_zero: bool = False) -> float:
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise ConfigError(f"{where}: must be {'non-negative' if allow_zero else 'positive'}, got {value}")
    return value


def _dump(table: dict[str, Any], prefix: str = "") -> str:
    """TOML text of a two-level table of scalars and lists (the sim file's shape)."""
    lines = [f"{k} = {_value(v)}" for k, v in table.items() if not isinstance(v, dict)]
    for k, v in table.items():
        if isinstance(v, dict):
            lines.append(f"\n[{prefix}{k}]")
            lines.append(_dump(v, f"{prefix}{k}."))
    return "\n".join(lines)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def _pos(t: dict[str, Any], key: str, section: str, allow_zero: bool = False) -> float:
    return _positive(get(t, key, section, float), f"{section}.{key}", allow_zero)


def _object(t: dict[str, Any]) -> ObjectConfig:
    obj = ObjectConfig(
        name=get(t, "name", "object", str),
        longest_side=_pos(t, "longest_side", "object"),
        position=get_vector(t, "position", "object", 2),
        yaw=np.radians(get(t, "yaw_deg", "object", float)),
    )
    if not np.isfinite(obj.position).all():
        raise ConfigError("object.position: must be finite")
    return obj


def _spring(t: dict[str, Any]) -> SpringConfig:
    return SpringConfig(
        max_compression=_pos(t, "max_compression", "spring"),
        impact_gain=_pos(t, "impact_gain", "spring", allow_zero=True),
        ringing_hz=_pos(t, "ringing_hz", "spring"),
        ringing_decay_s=_pos(t, "ringing_decay_s", "spring"),
        release_time_s=_pos(t, "release_time_s", "spring"),
    )


def _sensor(t: dict[str, Any]) -> SensorNoiseConfig:
    sensor = SensorNoiseConfig(
        rate_hz=_pos(t, "rate_hz", "sensor"),
        yaw_offset=np.radians(get(t, "yaw_offset_deg", "sensor", float)),
        orientation_noise=np.radians(_pos(t, "orientation_noise_deg", "sensor", allow_zero=True)),
        orientation_noise_tau_s=_pos(t, "orientation_noise_tau_s", "sensor"),
        accel_noise=_pos(t, "accel_noise", "sensor", allow_zero=True),
        gyro_noise=np.radians(_pos(t, "gyro_noise_dps", "sensor", allow_zero=True)),
        warmup_s=_pos(t, "warmup_s", "sensor", allow_zero=True),
    )
    if not 1.0 <= sensor.rate_hz <= 1000.0:
        raise ConfigError(f"sensor.rate_hz: must be 1..1000, got {sensor.rate_hz}")
    if not np.isfinite(sensor.yaw_offset):
        raise ConfigError("sensor.yaw_offset_deg: must be finite")
    return sensor


def load_sim_config(
    path: str | Path | None = None,
    seed: int = 0,
    overrides: dict[str, Any] | None = None,
    arm_defaults: dict[str, Any] | None = None,
) -> SimConfig:
    """The default sim parameters, overridden by the arm file's [sim] table (`arm_defaults`), then by
    the file at `path` if given, then by `overrides` (same shape as the file, e.g.
    {"object": {"name": "halfpipe"}} for `record --sim halfpipe`); `seed` seeds every noise source."""
    table = tomllib.loads(_default_text())
    where = DEFAULT_SIM
    if arm_defaults:
        table = _merge(table, arm_defaults, "the arm file's [sim] table")
    if path is not None:
        user, _ = read_toml(path)
        where = str(path)
        table = _merge(table, user, where)
    if overrides:
        table = _merge(table, overrides, "sim overrides")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: must be a non-negative integer, got {seed!r}")
    arm_t = get(table, "arm", where, dict)
    mot_t = get(table, "motion", where, dict)
    obj = _object(get(table, "object", where, dict))
    spring = _spring(get(table, "spring", where, dict))
    sensor = _sensor(get(table, "sensor", where, dict))
    return SimConfig(
        seed=seed,
        time_scale=_pos(table, "time_scale", where),
        lockstep=get(table, "lockstep", where, bool),
        object=obj,
        link_length_error_std=_pos(arm_t, "link_length_error_std", "arm", allow_zero=True),
        spring=spring,
        sensor=sensor,
        approach_speed=_pos(mot_t, "approach_speed", "motion"),
        retract_speed=_pos(mot_t, "retract_speed", "motion"),
        source=_default_text() if path is None and not overrides and not arm_defaults else _dump(table),
    )
