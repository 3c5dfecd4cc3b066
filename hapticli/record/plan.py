"""Exploration plans: a list of approach rays for the sensor pad, read from and written to TOML.

A ray is where the pad's centre starts (outside the object), the direction it moves in (the finger points
along it), how far it may go before the move counts as a miss, and optionally its own approach speed.
Everything is in the arm's base frame, SI units. A plan file looks like:

    approach_speed = 0.02        # m/s, default for every ray
    clearance_z = 0.20           # optional: travel between rays via this height (m) over the table
    [[rays]]
    start = [0.30, 0.0, 0.15]
    direction = [0.0, 0.0, -1.0]
    max_travel = 0.06
    speed = 0.01                 # optional, m/s, overrides approach_speed for this ray
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.toml import get, get_vector, read_toml
from hapticli.errors import ConfigError

DEFAULT_APPROACH_SPEED = 0.02  # m/s: slow enough for the spring to take the impact, fast enough for a spike
MAX_APPROACH_SPEED = 0.2  # m/s: beyond this a guarded move is not guarded any more


@dataclass(frozen=True)
class ApproachRay:
    start: np.ndarray  # (3,) m, pad centre at the start of the guarded move
    direction: np.ndarray  # (3,) unit, the finger's pointing direction and the direction of travel
    max_travel: float  # m
    speed: float  # m/s

    def point(self, s: float) -> np.ndarray:
        """The pad centre after travelling s metres along the ray."""
        return self.start + s * self.direction


@dataclass(frozen=True)
class Plan:
    rays: tuple[ApproachRay, ...]
    approach_speed: float
    clearance_z: float | None  # travel between rays via this height, or straight in joint space
    origin: str  # where the plan came from: a file name or how it was generated (for metadata)

    def to_toml(self) -> str:
        """The plan as a plan file (the same text load_plan reads), e.g. for session metadata."""
        lines = [f"# {self.origin}", f"approach_speed = {self.approach_speed!r}"]
        if self.clearance_z is not None:
            lines.append(f"clearance_z = {self.clearance_z!r}")
        for ray in self.rays:
            lines += [
                "",
                "[[rays]]",
                f"start = [{', '.join(f'{v:.6f}' for v in ray.start)}]",
                f"direction = [{', '.join(f'{v:.6f}' for v in ray.direction)}]",
                f"max_travel = {ray.max_travel:.6f}",
                f"speed = {ray.speed!r}",
            ]
        return "\n".join(lines) + "\n"


def _speed(value: float, where: str) -> float:
    if not 0 < value <= MAX_APPROACH_SPEED:
        raise ConfigError(f"{where}: approach speed must be in (0, {MAX_APPROACH_SPEED}] m/s, got {value}")
    return value


def parse_plan(table: dict[str, Any], where: str) -> Plan:
    """A Plan from a parsed plan table; errors name the file and the ray (`rays[3].direction`)."""
    approach_speed = _speed(get(table, "approach_speed", where, float, DEFAULT_APPROACH_SPEED),
                            f"{where}: approach_speed")
    clearance_z = get(table, "clearance_z", where, float, None)
    if clearance_z is not None and not np.isfinite(clearance_z):
        raise ConfigError(f"{where}: clearance_z must be a finite height in m")
    rays_t = get(table, "rays", where, list)
    if not rays_t:
        raise ConfigError(f"{where}: the plan has no rays")
    rays = []
    for i, t in enumerate(rays_t):
        w = f"{where}: rays[{i}]"
        if not isinstance(t, dict):
            raise ConfigError(f"{w}: expected a table with start, direction, max_travel")
        start = get_vector(t, "start", w, 3)
        direction = get_vector(t, "direction", w, 3)
        norm = float(np.linalg.norm(direction))
        if not np.all(np.isfinite(start)) or not np.isfinite(norm) or norm < 1e-9:
            raise ConfigError(f"{w}: start must be finite and direction a non-zero vector")
        max_travel = get(t, "max_travel", w, float)
        if not 0 < max_travel <= 1.0:
            raise ConfigError(f"{w}.max_travel: must be in (0, 1] m, got {max_travel}")
        speed = _speed(get(t, "speed", w, float, approach_speed), f"{w}.speed")
        rays.append(ApproachRay(start, direction / norm, max_travel, speed))
    return Plan(tuple(rays), approach_speed, clearance_z, where)


def load_plan(path: str | Path) -> Plan:
    """Read a plan file (TOML syntax errors carry the line, value errors name the ray)."""
    table, _ = read_toml(path)
    return parse_plan(table, str(path))
