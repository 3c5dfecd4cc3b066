"""How to read a recording hapticli did not write: which topics hold the IMU and the joint states, and
whether the IMU's acceleration includes gravity.

Apart from session/imu.py (numpy, scipy), so that the CLI's recording options and their help read it
without the numerical stack.
"""

from __future__ import annotations

from dataclasses import dataclass

from hapticli.session.schema import JOINT_STATES

GRAVITY_MODES = ("auto", "included", "removed")


@dataclass(frozen=True)
class TopicChoice:
    """Which topics of a recording hold the IMU and the joint states, and how to read them."""

    imu: str | None = None  # a sensor_msgs/Imu topic; None: the recording's only one
    joints: str = JOINT_STATES.name
    joint_names: tuple[str, ...] | None = None  # pick these joints out of larger joint states
    gravity: str = "auto"  # the acceleration: auto (told from the data), included (REP 145) or removed
