"""An arm's kinematic chain from a URDF, parsed by yourdfpy: the movable joints from a base link to a tip
link, in the arm file's own terms (each joint's origin in its parent's frame and its axis, the tip's fixed
transform after the last joint).

URDF chains interleave fixed joints (flanges, tool frames) with the movable ones; the arm file has no fixed
joints, so each run of fixed transforms is folded into the next movable joint's origin (or into the tip).
Revolute and continuous joints move; a prismatic, planar or floating joint on the chain is refused.
"""

from __future__ import annotations

import difflib
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.toml import get
from hapticli.errors import ConfigError

MOVABLE = ("revolute", "continuous")
URDF_KEYS = ("file", "base_link", "tip_link")  # an arm file's [urdf] table


@dataclass(frozen=True)
class ChainJoint:
    """A movable joint of the chain: geometry in the arm file's convention, and the URDF's limits."""

    name: str
    origin_xyz: np.ndarray  # (3,) m, in the previous movable joint's child frame (fixed joints folded in)
    origin_rpy: np.ndarray  # (3,) rad, fixed-axis roll-pitch-yaw
    axis: np.ndarray  # (3,) unit, in the joint frame
    lower: float | None  # rad; None: a continuous joint (no limits in the URDF)
    upper: float | None
    velocity: float | None  # rad/s


@dataclass(frozen=True)
class Chain:
    joints: tuple[ChainJoint, ...]
    tip_xyz: np.ndarray  # (3,) the tip link's frame in the last movable joint's child frame
    tip_rpy: np.ndarray


def _xyz_rpy(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A 4x4 transform as xyz and URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)); at pitch +-90 deg,
    where roll and yaw turn about one axis, all of it is yaw (a tool frame along x usually is)."""
    R = T[:3, :3]
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)
    if cos_pitch < 1e-12:
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    else:
        roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    return T[:3, 3].copy(), np.array([roll, pitch, yaw])


def _no_such_link(where: str, role: str, name: str, links: list[str]) -> ConfigError:
    close = difflib.get_close_matches(name, links, n=1)
    hint = f"; did you mean '{close[0]}'?" if close else f"; its links: {', '.join(links)}"
    return ConfigError(f"{where}: urdf.{role} '{name}' is not a link of the URDF{hint}")


def read_chain(urdf_text: str, base_link: str, tip_link: str, where: str) -> Chain:
    """The chain from `base_link` to `tip_link` of a URDF document (ConfigError naming what is wrong)."""
    import yourdfpy  # lxml and the URDF model only for arms that use one

    try:
        robot = yourdfpy.URDF.load(
            io.BytesIO(urdf_text.encode()), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        ).robot
    except Exception as exc:  # lxml's XMLSyntaxError, yourdfpy's ValueError/KeyError/AttributeError
        raise ConfigError(f"{where}: not a readable URDF ({type(exc).__name__}: {exc})") from None
    links = [link.name for link in robot.links]
    for role, name in (("base_link", base_link), ("tip_link", tip_link)):
        if name not in links:
            raise _no_such_link(where, role, name, links)
    into = {j.child: j for j in robot.joints}
    path = []
    link = tip_link
    while link != base_link:
        if link not in into:
            raise ConfigError(f"{where}: urdf.tip_link '{tip_link}' is not below urdf.base_link '{base_link}'")
        path.append(into[link])
        link = into[link].parent
    path.reverse()
    joints: list[ChainJoint] = []
    pending = np.eye(4)  # fixed transforms since the last movable joint
    for j in path:
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, float)
        if j.type == "fixed":
            pending = pending @ origin
            continue
        if j.type not in MOVABLE:
            raise ConfigError(f"{where}: joint '{j.name}' of the URDF chain is {j.type}; arms have revolute joints")
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, float)
        xyz, rpy = _xyz_rpy(pending @ origin)
        limited = j.type == "revolute" and j.limit is not None
        velocity = j.limit.velocity if j.limit is not None else None
        joints.append(
            ChainJoint(
                j.name,
                xyz,
                rpy,
                axis / np.linalg.norm(axis),
                float(j.limit.lower) if limited and j.limit.lower is not None else None,
                float(j.limit.upper) if limited and j.limit.upper is not None else None,
                float(velocity) if velocity else None,
            )
        )
        pending = np.eye(4)
    if not joints:
        raise ConfigError(f"{where}: no movable joint between urdf.base_link '{base_link}' and '{tip_link}'")
    tip_xyz, tip_rpy = _xyz_rpy(pending)
    return Chain(tuple(joints), tip_xyz, tip_rpy)


def arm_chain(table: dict[str, Any], where: str, base_dir: Path | None, urdf_text: str | None) -> tuple[Chain, str]:
    """The arm file's [urdf] table (file, base_link, tip_link) read: the chain and the URDF's text (kept
    with the arm file's in session metadata). `urdf_text` (from a session) stands in for the file; a
    relative file is found beside the arm file."""
    file = get(table, "file", where, str)
    base_link = get(table, "base_link", where, str)
    tip_link = get(table, "tip_link", where, str)
    if urdf_text is None:
        path = Path(file) if base_dir is None or Path(file).is_absolute() else base_dir / file
        try:
            urdf_text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"{where}: urdf.file: cannot read {path} ({getattr(exc, 'strerror', None) or exc})"
            ) from None
    return read_chain(urdf_text, base_link, tip_link, f"{where}.file {file}"), urdf_text


def check_joint_order(names: list[str | None], chain: Chain, where: str) -> None:
    """The arm file's [[joints]] name the chain's movable joints, base to tip (drive parameters per joint)."""
    expected = [j.name for j in chain.joints]
    if names != expected:
        raise ConfigError(
            f"{where}: [[joints]] must name the URDF chain's movable joints from base to tip, "
            f"{', '.join(expected)}; got {', '.join(map(str, names))}"
        )
