"""Waiting for a JointBus to arrive, for the driver's tests and the hardware benchmark (the recorder waits
with its own poll: hapticli.record.motion)."""

from __future__ import annotations

import numpy as np

from hapticli.config.arm import ArmConfig
from hapticli.hardware import cia402
from hapticli.hardware.clock import Clock
from hapticli.hardware.joints import JointBus

TOLERANCE_COUNTS = 2  # encoder counts from the target that count as there


def wait_reached(bus: JointBus, arm: ArmConfig, q: np.ndarray, clock: Clock, timeout: float) -> bool:
    """True once the latest state has every drive reporting target reached (CiA 402 statusword bit 10)
    within TOLERANCE_COUNTS of q; False after `timeout` session seconds. A fault the bus notices is raised
    by its latest()."""
    tolerance = TOLERANCE_COUNTS / np.array([j.counts_per_radian for j in arm.joints])
    deadline = clock.now() + timeout
    while True:
        s = bus.latest()
        reached = np.all((np.asarray(s.statusword, dtype=np.int64) & cia402.SW_TARGET_REACHED) != 0)
        if reached and np.all(np.abs(np.asarray(s.position) - q) <= tolerance):
            return True
        if clock.now() > deadline:
            return False
        clock.sleep(arm.bus.tpdo_period_ms / 1000.0)
