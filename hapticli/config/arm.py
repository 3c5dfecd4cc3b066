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

from hapticli.config.toml import get, get_vector, read_toml
from hapticli.config.urdf import ChainJoint, arm_chain, check_joint_order
from hapticli.errors import ConfigError

SHIPPED_ARMS = ("planar4", "arm6")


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


def _joint(t: dict[str, Any], i: int, link: ChainJoint | None = None) -> JointConfig:
    """One [[joints]] entry; with `link` (its URDF joint) the geometry and default limits come from there."""
    w = f"joints[{i}]"
    if link is not None:
        for key in ("origin_xyz", "origin_rpy", "axis"):
            if key in t:
                raise ConfigError(f"{w}.{key}: joint '{link.name}' takes its geometry from the URDF")

    def from_urdf(value: Any) -> Any:
        return ... if value is None else value  # no URDF value: the key is required

    lower = get(t, "lower", w, float, from_urdf(link and link.lower))
    upper = get(t, "upper", w, float, from_urdf(link and link.upper))
    if not lower < upper:
        raise ConfigError(f"{w}: lower limit {lower} must be below upper limit {upper}")
    joint = JointConfig(
        name=get(t, "name", w, str),
        node_id=get(t, "node_id", w, int),
        counts_per_radian=get(t, "counts_per_radian", w, float),
        zero_offset=get(t, "zero_offset", w, int, 0),
        lower=lower,
        upper=upper,
        max_velocity=get(t, "max_velocity", w, float, from_urdf(link and link.velocity)),
        max_acceleration=get(t, "max_acceleration", w, float),
        origin_xyz=link.origin_xyz if link else get_vector(t, "origin_xyz", w, 3, [0.0, 0.0, 0.0]),
        origin_rpy=link.origin_rpy if link else get_vector(t, "origin_rpy", w, 3, [0.0, 0.0, 0.0]),
        axis=link.axis if link else _unit(get_vector(t, "axis", w, 3), f"{w}.axis"),
    )
    if not 1 <= joint.node_id <= 127:
        raise ConfigError(f"{w}.node_id: CANopen node ids are 1..127, got {joint.node_id}")
    for key in ("counts_per_radian", "max_velocity", "max_acceleration"):
        if getattr(joint, key) <= 0:
            raise ConfigError(f"{w}.{key}: must be positive")
    return joint


def parse_arm(
    table: dict[str, Any], source: str, where: str, base_dir: Path | None = None, urdf_text: str | None = None
) -> ArmConfig:
    """Build an ArmConfig from a parsed TOML table (`where` names the file in errors; a [urdf] file is
    found relative to `base_dir`, or given as `urdf_text`)."""
    bus_t = get(table, "bus", where, dict, {})
    bus = BusConfig(
        interface=get(bus_t, "interface", "bus", str, None),
        channel=get(bus_t, "channel", "bus", (str, int), None),
        bitrate=get(bus_t, "bitrate", "bus", int, None),
        config_file=get(bus_t, "config_file", "bus", str, None),
        tpdo_period_ms=get(bus_t, "tpdo_period_ms", "bus", int, 10),
    )
    if bus.channel is not None:
        bus = BusConfig(bus.interface, str(bus.channel), bus.bitrate, bus.config_file, bus.tpdo_period_ms)
    if not 1 <= bus.tpdo_period_ms <= 20:
        raise ConfigError(f"{where}: bus.tpdo_period_ms must be 1..20 (50 Hz or faster)")
    joints_t = get(table, "joints", where, list)
    if not joints_t:
        raise ConfigError(f"{where}: the arm has no joints")
    urdf_t = get(table, "urdf", where, dict, None)
    chain, urdf_text = arm_chain(urdf_t, where, base_dir, urdf_text) if urdf_t is not None else (None, None)
    if chain is not None:
        check_joint_order([get(j, "name", f"joints[{i}]", str) for i, j in enumerate(joints_t)], chain, where)
        if "tip" in table:
            raise ConfigError(f"{where}: [tip]: the fingertip frame is the URDF's urdf.tip_link")
    joints = tuple(_joint(j, i, chain.joints[i] if chain else None) for i, j in enumerate(joints_t))
    ids = [j.node_id for j in joints]
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{where}: node ids must be distinct, got {ids}")
    tip_t = get(table, "tip", where, dict) if chain is None else {}
    sensor_t = get(table, "sensor", where, dict)
    sensor = SensorConfig(
        port=get(sensor_t, "port", "sensor", str, "/dev/ttyACM0"),
        baudrate=get(sensor_t, "baudrate", "sensor", int, 1_000_000),
        spring_length=get(sensor_t, "spring_length", "sensor", float),
        max_bend=np.radians(get(sensor_t, "max_bend_deg", "sensor", float)),
        mount_rpy=get_vector(sensor_t, "mount_rpy", "sensor", 3, [0.0, 0.0, 0.0]),
        face_axis=_unit(get_vector(sensor_t, "face_axis", "sensor", 3, [0.0, 0.0, 1.0]), "sensor.face_axis"),
    )
    plane = get(table, "plane_normal", where, list, None)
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
        tip_xyz=chain.tip_xyz if chain else get_vector(tip_t, "origin_xyz", "tip", 3),
        tip_rpy=chain.tip_rpy if chain else get_vector(tip_t, "origin_rpy", "tip", 3, [0.0, 0.0, 0.0]),
        sensor=sensor,
        plane_normal=None if plane is None else _unit(get_vector(table, "plane_normal", where, 3), "plane_normal"),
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
