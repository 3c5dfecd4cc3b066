"""Exploration plans: a list of approach rays for the sensor pad, read from and written to TOML.

A ray is where the pad's centre starts (outside the object), the direction it moves in (the finger points
along it), how far it may go before the move counts as a miss, and optionally its own approach speed.
Everything is in the arm's base frame, SI units. A plan file looks like:

    approach_speed = 0.02        # m/s, default for every ray
    safe_height = 0.20           # optional: travel between rays at this height (m) over the table
    [[rays]]
    start = [0.30, 0.0, 0.15]
    direction = [0.0, 0.0, -1.0]
    max_travel = 0.06
    speed = 0.01                 # optional, m/s, overrides approach_speed for this ray

Between rays the pad rises vertically from a ray's start to the safe height, crosses at that height and
descends vertically to the next start (hapticli.record.travel), so the safe height must clear the object
and every ray start must have nothing above it. Without `safe_height` the recorder uses the object's
bounding box when it knows the object (simulation, `--object`), else the highest ray start plus
SAFE_MARGIN: a plan for an object taller than its highest start must say `safe_height`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hapticli.config.toml import check_keys, get, get_vector, read_toml
from hapticli.errors import ConfigError

DEFAULT_APPROACH_SPEED = 0.02  # m/s: slow enough for the spring to take the impact, fast enough for a spike
MAX_APPROACH_SPEED = 0.2  # m/s: beyond this a guarded move is not guarded any more
SAFE_MARGIN = 0.03  # m above the highest ray start (or the object's top plus a ray's stand-off) for travel
PLAN_KEYS = ("approach_speed", "safe_height", "rays")
RAY_KEYS = ("start", "direction", "max_travel", "speed")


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
    safe_height: float | None  # travel between rays at this height (m), None: see travel_height
    origin: str  # where the plan came from: a file name or how it was generated (for metadata)

    @property
    def planned(self) -> int:
        return len(self.rays)

    def next_ray(self, outcomes: Sequence[object], events: object = None) -> ApproachRay | None:
        """The rays in order, one per outcome so far (a fixed plan does not look at what they found, and
        has no decisions to record in `events`)."""
        return self.rays[len(outcomes)] if len(outcomes) < len(self.rays) else None

    def travel_height(self) -> float:
        """The height of the travel between rays: the plan's safe height, else above its highest start."""
        if self.safe_height is not None:
            return self.safe_height
        return float(max(r.start[2] for r in self.rays) + SAFE_MARGIN)

    def with_object(self, top: float, standoff: float) -> Plan:
        """The plan with a safe height over an object whose top is at `top` (m) when it has none (rays
        stand `standoff` off the surface, so the lowest safe height is the top plus that and the margin)."""
        if self.safe_height is not None:
            return self
        return replace(self, safe_height=float(top + standoff + SAFE_MARGIN))

    def to_toml(self) -> str:
        """The plan as a plan file (the same text load_plan reads), e.g. for session metadata."""
        lines = [f"# {self.origin}", f"approach_speed = {self.approach_speed!r}"]
        if self.safe_height is not None:
            lines.append(f"safe_height = {self.safe_height!r}")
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
    check_keys(table, PLAN_KEYS, where)
    approach_speed = _speed(
        get(table, "approach_speed", where, float, DEFAULT_APPROACH_SPEED), f"{where}: approach_speed"
    )
    safe_height = get(table, "safe_height", where, float, None)
    if safe_height is not None and not (np.isfinite(safe_height) and safe_height > 0):
        raise ConfigError(f"{where}: safe_height must be a positive height in m over the table")
    rays_t = get(table, "rays", where, list)
    if not rays_t:
        raise ConfigError(f"{where}: the plan has no rays")
    rays = []
    for i, t in enumerate(rays_t):
        w = f"{where}: rays[{i}]"
        if not isinstance(t, dict):
            raise ConfigError(f"{w}: expected a table with start, direction, max_travel")
        check_keys(t, RAY_KEYS, w)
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
    return Plan(tuple(rays), approach_speed, safe_height, where)


def load_plan(path: str | Path) -> Plan:
    """Read a plan file (TOML syntax errors carry the line, value errors name the ray)."""
    table, _ = read_toml(path)
    return parse_plan(table, str(path))
