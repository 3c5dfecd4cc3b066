"""The arm file: bus, joints (drive parameters and kinematics), fingertip sensor mounting.

One TOML file describes a real arm completely, so that `record` can drive it and `detect` can compute
forward kinematics from a session alone (the file's text is stored in the session's metadata).
Kinematics are URDF-like: each joint has a fixed origin (xyz, rpy) in its parent's frame and rotates
about `axis` by its angle; the tip (fingertip frame) follows the last joint. The fingertip frame's +z
is the finger's pointing direction. See hapticli/arms/planar4.toml for a documented example. Instead of
the geometry, an arm file may name a URDF and its base and tip links ([urdf], config/urdf.py); the joints
then only give their drive parameters (limits and velocity default to the URDF's): see
hapticli/arms/planar4_urdf.toml.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.toml import check_keys, get, get_vector, in_range, read_toml
from hapticli.config.urdf import URDF_KEYS, ChainJoint, arm_chain, check_joint_order
from hapticli.errors import ConfigError

SHIPPED_ARMS = ("planar4", "arm6")

# The keys each table of an arm file may have; any other key is refused as a typo (with the closest of
# these). A new key of the format is added here and read in parse_arm, _joint or _sensor.
KEYS = {
    "arm": ("name", "plane_normal", "home", "bus", "joints", "tip", "sensor", "sim", "urdf"),
    "bus": ("interface", "channel", "bitrate", "config_file", "tpdo_period_ms"),
    "joints": (
        "name",
        "node_id",
        "counts_per_radian",
        "zero_offset",
        "lower",
        "upper",
        "max_velocity",
        "max_acceleration",
        "origin_xyz",
        "origin_rpy",
        "axis",
    ),
    "tip": ("origin_xyz", "origin_rpy"),
    "sensor": ("port", "baudrate", "spring_length", "max_bend_deg", "pad_radius", "mount_rpy", "face_axis"),
    "urdf": URDF_KEYS,
}
INT32 = (-(2**31), 2**31 - 1)  # CiA 402 positions are INTEGER32
# m: the pad's radius when an arm file does not say (sessions recorded before the key existed were simulated
# with this pad), and the largest a fingertip pad may have
PAD_RADIUS = 0.008
MAX_PAD_RADIUS = 0.05


@dataclass(frozen=True)
class BusConfig:
    """python-can bus: interface/channel/bitrate, or python-can's own config file."""

    interface: str | None
    channel: str | None
    bitrate: int | None
    config_file: str | None
    tpdo_period_ms: int  # how often the drives send actual position + statusword


@dataclass(frozen=True)
class JointConfig:
    name: str
    node_id: int
    counts_per_radian: float
    zero_offset: int  # drive counts at joint angle 0
    lower: float  # rad
    upper: float  # rad
    max_velocity: float  # rad/s
    max_acceleration: float  # rad/s^2
    origin_xyz: np.ndarray  # (3,) m, in the parent link frame
    origin_rpy: np.ndarray  # (3,) rad, fixed-axis roll-pitch-yaw
    axis: np.ndarray  # (3,) unit rotation axis in the joint frame

    def to_counts(self, angle: float) -> int:
        return round(self.zero_offset + angle * self.counts_per_radian)

    def to_angle(self, counts: int) -> float:
        return (counts - self.zero_offset) / self.counts_per_radian


@dataclass(frozen=True)
class SensorConfig:
    """The spring-mounted BNO055 at the fingertip and the serial link to its Arduino."""

    port: str  # any URL pyserial accepts
    baudrate: int
    spring_length: float  # m, from the fingertip frame's origin to the sensor pad's centre, unbent
    max_bend: float  # rad, the spring's largest bend before the pad rests on its edge
    pad_radius: float  # m, from the pad's centre to its rim, where a pad bent to max_bend touches
    mount_rpy: np.ndarray  # sensor body frame in the fingertip frame (neutral pose)
    face_axis: np.ndarray  # the pad's outward face normal in the sensor body frame


@dataclass(frozen=True)
class ArmConfig:
    name: str
    bus: BusConfig
    joints: tuple[JointConfig, ...]
    tip_xyz: np.ndarray  # fingertip frame in the last link frame
    tip_rpy: np.ndarray
    sensor: SensorConfig
    plane_normal: np.ndarray | None  # planar arms: every tip position lies in the plane through the base
    source: str  # the file's text, for session metadata
    home: np.ndarray  # (J,) rad: the parking pose, where the simulated drives power up (a real arm is
    # parked there before a session: the recorder's first travel leg starts wherever the arm is, and a
    # stretched-out zero pose is singular for inverse kinematics)
    sim_defaults: dict  # the arm file's [sim] table: sim-file keys for this arm's simulated bench (e.g.
    # where the object stands), applied before a sim file's own
    urdf: str | None = None  # the URDF's text, when the geometry comes from one (for session metadata)

    @property
    def dof(self) -> int:
        return len(self.joints)

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])


def _unit(v: np.ndarray, where: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not np.isfinite(n) or n < 1e-12:
        raise ConfigError(f"{where}: must be a non-zero vector")
    return v / n


def _table(table: dict[str, Any], key: str, where: str, default: Any = ...) -> tuple[dict[str, Any], str]:
    """A sub-table with its allowed keys checked, and the `where` that names it in errors."""
    sub = get(table, key, where, dict, default)
    inner = f"{where}: {key}"
    check_keys(sub, KEYS[key], inner)
    return sub, inner


def _positive(t: dict[str, Any], key: str, where: str, kind: type = float, default: Any = ...) -> Any:
    return in_range(get(t, key, where, kind, default), f"{where}.{key}", 0, open_low=True)


def _joint(t: Any, where: str, link: ChainJoint | None = None) -> JointConfig:
    """One [[joints]] entry; with `link` (its URDF joint) the geometry and default limits come from there."""
    if not isinstance(t, dict):
        raise ConfigError(f"{where}: expected a table, got {t!r}")
    check_keys(t, KEYS["joints"], where)
    if link is not None:
        for key in ("origin_xyz", "origin_rpy", "axis"):
            if key in t:
                raise ConfigError(f"{where}.{key}: joint '{link.name}' takes its geometry from the URDF")

    def from_urdf(value: Any) -> Any:
        return ... if value is None else value  # no URDF value: the key is required

    lower = get(t, "lower", where, float, from_urdf(link and link.lower))
    upper = get(t, "upper", where, float, from_urdf(link and link.upper))
    if not lower < upper:
        raise ConfigError(f"{where}: lower limit {lower} must be below upper limit {upper}")
    node_id = get(t, "node_id", where, int)
    if not 1 <= node_id <= 127:
        raise ConfigError(f"{where}.node_id: CANopen node ids are 1..127, got {node_id}")
    return JointConfig(
        name=get(t, "name", where, str),
        node_id=node_id,
        counts_per_radian=_positive(t, "counts_per_radian", where),
        zero_offset=int(in_range(get(t, "zero_offset", where, int, 0), f"{where}.zero_offset", *INT32)),
        lower=lower,
        upper=upper,
        max_velocity=_positive(t, "max_velocity", where, float, from_urdf(link and link.velocity)),
        max_acceleration=_positive(t, "max_acceleration", where),
        origin_xyz=link.origin_xyz if link else get_vector(t, "origin_xyz", where, 3, [0.0, 0.0, 0.0]),
        origin_rpy=link.origin_rpy if link else get_vector(t, "origin_rpy", where, 3, [0.0, 0.0, 0.0]),
        axis=link.axis if link else _unit(get_vector(t, "axis", where, 3), f"{where}.axis"),
    )


def _bus(table: dict[str, Any], where: str) -> BusConfig:
    t, w = _table(table, "bus", where, {})
    channel = get(t, "channel", w, (str, int), None)
    bus = BusConfig(
        interface=get(t, "interface", w, str, None),
        channel=None if channel is None else str(channel),
        bitrate=_positive(t, "bitrate", w, int, None) if "bitrate" in t else None,
        config_file=get(t, "config_file", w, str, None),
        tpdo_period_ms=get(t, "tpdo_period_ms", w, int, 10),
    )
    if not 1 <= bus.tpdo_period_ms <= 20:
        raise ConfigError(f"{w}.tpdo_period_ms: must be 1..20 (50 Hz or faster), got {bus.tpdo_period_ms}")
    return bus


def _sensor(table: dict[str, Any], where: str) -> SensorConfig:
    t, w = _table(table, "sensor", where)
    return SensorConfig(
        port=get(t, "port", w, str, "/dev/ttyACM0"),
        baudrate=_positive(t, "baudrate", w, int, 1_000_000),
        spring_length=_positive(t, "spring_length", w),
        max_bend=np.radians(in_range(get(t, "max_bend_deg", w, float), f"{w}.max_bend_deg", 0, 90, open_low=True)),
        pad_radius=in_range(
            get(t, "pad_radius", w, float, PAD_RADIUS), f"{w}.pad_radius", 0, MAX_PAD_RADIUS, open_low=True
        ),
        mount_rpy=get_vector(t, "mount_rpy", w, 3, [0.0, 0.0, 0.0]),
        face_axis=_unit(get_vector(t, "face_axis", w, 3, [0.0, 0.0, 1.0]), f"{w}.face_axis"),
    )


def parse_arm(
    table: dict[str, Any], source: str, where: str, base_dir: Path | None = None, urdf_text: str | None = None
) -> ArmConfig:
    """Build an ArmConfig from a parsed TOML table (`where` names the file in errors; a [urdf] file is
    found relative to `base_dir`, or given as `urdf_text`)."""
    check_keys(table, KEYS["arm"], where)
    bus = _bus(table, where)
    joints_t = get(table, "joints", where, list)
    if not joints_t:
        raise ConfigError(f"{where}: the arm has no joints")
    chain = None
    if "urdf" in table:
        urdf_t, urdf_w = _table(table, "urdf", where)
        chain, urdf_text = arm_chain(urdf_t, urdf_w, base_dir, urdf_text)
        names = [j.get("name") if isinstance(j, dict) else None for j in joints_t]
        check_joint_order(names, chain, where)
        if "tip" in table:
            raise ConfigError(f"{where}: [tip]: the fingertip frame is the URDF's urdf.tip_link")
    else:
        urdf_text = None
    joints = tuple(
        _joint(j, f"{where}: joints[{i}]", chain.joints[i] if chain else None) for i, j in enumerate(joints_t)
    )
    ids = [j.node_id for j in joints]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{where}: node ids must be distinct, got {ids}")
    tip_t, tip_w = _table(table, "tip", where) if chain is None else ({}, "")
    plane = None
    if "plane_normal" in table:
        plane = _unit(get_vector(table, "plane_normal", where, 3), f"{where}: plane_normal")
    home = get_vector(table, "home", where, len(joints), [0.0] * len(joints))
    for joint, angle in zip(joints, home, strict=True):
        if not joint.lower <= angle <= joint.upper:
            raise ConfigError(
                f"{where}: home angle {angle} of joint {joint.name} is outside its limits "
                f"[{joint.lower}, {joint.upper}]"
            )
    return ArmConfig(
        name=get(table, "name", where, str),
        bus=bus,
        joints=joints,
        tip_xyz=chain.tip_xyz if chain else get_vector(tip_t, "origin_xyz", tip_w, 3),
        tip_rpy=chain.tip_rpy if chain else get_vector(tip_t, "origin_rpy", tip_w, 3, [0.0, 0.0, 0.0]),
        sensor=_sensor(table, where),
        plane_normal=None
        if plane is None
        else _unit(get_vector(table, "plane_normal", where, 3), f"{where}: plane_normal"),
        source=source,
        home=home,
        sim_defaults=get(table, "sim", where, dict, {}),
        urdf=urdf_text,
    )


def load_arm(name_or_path: str | Path) -> ArmConfig:
    """A shipped arm by name ('planar4', 'arm6') or an arm file by path."""
    if str(name_or_path) in SHIPPED_ARMS:
        text = resources.files("hapticli.arms").joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        return arm_from_text(text, str(name_or_path))
    table, text = read_toml(name_or_path)
    return parse_arm(table, text, str(name_or_path), base_dir=Path(name_or_path).parent)


def arm_from_text(text: str, where: str = "arm metadata", urdf_text: str | None = None) -> ArmConfig:
    """An arm from TOML text (a shipped arm, or the text stored in a session with its URDF's)."""
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: TOML error: {exc}") from None
    return parse_arm(table, text, where, urdf_text=urdf_text)
