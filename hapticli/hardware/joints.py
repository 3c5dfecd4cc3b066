"""The arm's joints as one small interface: enable, move to set-points, report state.

CanOpenJointBus (hardware/canopen_bus.py) implements it over CANopen CiA 402; the recorder only sees
JointBus, so simulated and real drives are driven by the same code.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Self

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.errors import InputError
from hapticli.samples import JointSample


class JointBus(ABC):
    """A whole arm's drives."""

    @abstractmethod
    def enable(self) -> None:
        """Bring every drive to Operation Enabled in profile position mode."""

    @abstractmethod
    def move_to(self, q: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """New set-points (rad), non-blocking; InputError naming the joint if one is outside its limits."""

    @abstractmethod
    def latest(self) -> JointSample:
        """The last state the drives reported."""

    @abstractmethod
    def subscribe(self, callback: Callable[[JointSample], None]) -> None:
        """Call `callback` with every new JointSample (from the bus thread: keep it short)."""

    @abstractmethod
    def quick_stop(self) -> None: ...

    @abstractmethod
    def disable(self) -> None: ...

    @abstractmethod
    def close(self) -> None:
        """Quick stop and disable if enabled, then release the bus."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_targets(arm: ArmConfig, q: np.ndarray, velocity: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Validated (q, velocity) for `arm`: InputError naming the first joint whose value is not allowed."""
    q = np.asarray(q, dtype=float)
    if q.shape != (arm.dof,):
        raise InputError(f"joint target: expected {arm.dof} angles for arm {arm.name}, got shape {q.shape}")
    v = np.array([j.max_velocity for j in arm.joints]) if velocity is None else np.asarray(velocity, dtype=float)
    if v.shape != (arm.dof,):
        raise InputError(f"joint velocity: expected {arm.dof} values for arm {arm.name}, got shape {v.shape}")
    for joint, angle, speed in zip(arm.joints, q, v, strict=True):
        if not np.isfinite(angle) or not joint.lower <= angle <= joint.upper:
            raise InputError(
                f"joint {joint.name}: target {angle:.4f} rad is outside its limits [{joint.lower}, {joint.upper}]"
            )
        if not np.isfinite(speed) or not 0 < speed <= joint.max_velocity:
            raise InputError(f"joint {joint.name}: velocity {speed:.4f} rad/s must be in (0, {joint.max_velocity}]")
    return q, v
